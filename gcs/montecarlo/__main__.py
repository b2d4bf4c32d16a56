"""``python -m gcs.montecarlo``: the ``otter-gcs montecarlo`` and ``report`` subcommands.

``python -m gcs.montecarlo --missions ...`` (or ``export``/``replay``) is ``otter-gcs
montecarlo ...``; ``python -m gcs.montecarlo report DB --out DIR`` is ``otter-gcs report``.
"""

import sys

from gcs.montecarlo.cli import main

if __name__ == "__main__":
    argv = sys.argv[1:]
    if not argv or argv[0] not in ("montecarlo", "report", "-h", "--help"):
        argv = ["montecarlo", *argv]
    sys.exit(main(argv))
