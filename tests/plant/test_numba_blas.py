"""numba's BLAS and LAPACK from scipy's two Cython modules, without the ``scipy.linalg``
package (plant.numba_blas): the same linear algebra, a start-up that does not import the
package, and the package still whole for code that imports it afterwards."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _run(code: str) -> str:
    done = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stderr[-3000:]
    return done.stdout


def test_kernels_get_the_same_linear_algebra_without_the_scipy_linalg_package() -> None:
    out = _run(
        """
        import sys
        import numpy as np
        from numba import njit
        from plant.numba_blas import provide_blas_modules

        provide_blas_modules()
        provide_blas_modules()  # a second call does nothing

        @njit
        def solve_and_square(a, b):
            return np.linalg.solve(a, b), a @ a, np.linalg.cholesky(a)

        a = np.array([[4.0, 1.0, 0.5], [1.0, 3.0, 0.2], [0.5, 0.2, 2.0]])
        b = np.array([1.0, -2.0, 0.5])
        x, aa, c = solve_and_square(a, b)
        print("scipy.linalg" in sys.modules)
        np.testing.assert_allclose(x, np.linalg.solve(a, b), rtol=1e-14)
        np.testing.assert_array_equal(aa, a @ a)
        np.testing.assert_allclose(c, np.linalg.cholesky(a), rtol=1e-14)

        import scipy.linalg  # the whole package afterwards, its solvers working
        from scipy.linalg import cython_blas
        print(np.allclose(scipy.linalg.solve(a, b), x), cython_blas.__name__)
        """
    )
    assert out.split() == ["False", "True", "scipy.linalg.cython_blas"]


def test_a_running_autopilot_imports_neither_scipy_linalg_nor_filterpy(tmp_path) -> None:
    # filterpy (the filter's reference in the tests) imports scipy.stats, and scipy.linalg
    # its whole package: a start-up that paid for either would be noticeably slower. The
    # program as a user starts it, with its plant core inside (every kernel of a first step
    # loads before it is ready), for two seconds; -X importtime names every module imported.
    done = subprocess.run(
        [sys.executable, "-X", "importtime", "-m", "autopilot.node.process",
         "--sim", "missions/thesis_case1.toml", "--gcs", "udpout:127.0.0.1:9",
         "--truth-log", str(tmp_path / "truth.csv"), "--duration", "2"],
        capture_output=True, text=True, timeout=300, cwd=ROOT,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    imported = {
        line.rsplit("|", 1)[1].strip()
        for line in done.stderr.splitlines()
        if line.startswith("import time:")
    }
    assert "numba.np.arraymath" in imported  # numba's CPU target was set up: kernels loaded
    assert "otter-autopilot: ready" in done.stderr
    assert "scipy.linalg" not in imported
    assert not any(name.split(".")[0] == "filterpy" for name in imported)
