"""Monte-Carlo study over missions and random scenarios (thesis 5.3, Table B.1, Figs. 5.12-5.14).

A study flies every (mission, run, course controller) through the real code paths in one
process per run (:func:`gcs.inprocess.run_in_process`): run i of a mission has the same random
scenario (initial current, Gauss-Markov noise, obstacles) for every controller, as in the
thesis. Runs execute in a process pool or on a Dask cluster and land, one row each, in an
SQLite database as soon as they finish; ``report`` turns the database into the thesis' table
and figures.

Modules: :mod:`.study` (what a study is), :mod:`.scenarios` (the draw of one run),
:mod:`.runner` (execution), :mod:`.database` (rows), :mod:`.progress` (the bar),
:mod:`.report` (Table B.1 and the figures), :mod:`.cli` (the command line).
"""

from gcs.montecarlo.study import MissionSpec, Study, StudyDistributions, StudyError

__all__ = ["MissionSpec", "Study", "StudyDistributions", "StudyError"]
