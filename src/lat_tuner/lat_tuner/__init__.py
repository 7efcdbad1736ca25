"""Automatic tuning of the lateral planner's cost weights (paper eq. 10, section 4).

Differential evolution over the CFP, with lat_sim's closed-loop cost J on the
training sections as the objective:

- ``tune``: ``tune(train, dcfp, settings, backend)``, the tuning itself;
- ``search/``: the problem's box, the DE settings, stepped DE with exact resume;
- ``backends/``: evaluators of a population (in process, reference, Dask, ROS);
- ``data``: train and test sections from prepared folders or bags;
- ``report``: ``tuned.yaml``, ``report.json``, ``report.md`` and the plot;
- ``validation``: a tuning replayed through a real planner node;
- ``experiment``: the paper's protocol over DCFP sets;
- ``paper_sets``: the paper's Tables 1-3;
- ``bench/``: benchmarks of the whole tool; ``cli/``: the executables;
- ``errors``: the package's error classes.
"""

from lat_planner.numba_cache import use_user_cache_dir

use_user_cache_dir()  # before any kernel module imports numba
