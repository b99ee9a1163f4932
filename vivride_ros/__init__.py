"""vivride: ride comfort and traffic advisories for bridges in vortex-induced vibration.

Pure numerics live in :mod:`vivride_ros.comfort` (ISO 2631-1, vehicle-road-VIV model) and
:mod:`vivride_ros.estimation` (VIV detection); :mod:`vivride_ros.ros` and :mod:`vivride_ros.bag`
are the thin ROS 2 / MCAP layer on top.
"""

import os as _os

# The numerics work on small matrices (a few sensors x a few thousand samples) many times a
# second; a multi-threaded BLAS only adds thread hand-offs there, and on a loaded 2-core machine
# they cost 10-80 ms per estimator update instead of ~1.5 ms (bench/bench_replay.py). Respect
# a user's explicit choice; this must run before numpy is first imported.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    _os.environ.setdefault(_var, "1")

__version__ = "0.1.0"
