"""vivride: ride comfort and traffic advisories for bridges in vortex-induced vibration.

Pure numerics live in :mod:`vivride_ros.comfort` (ISO 2631-1, vehicle-road-VIV model) and
:mod:`vivride_ros.estimation` (VIV detection); :mod:`vivride_ros.ros` and :mod:`vivride_ros.bag`
are the thin ROS 2 / MCAP layer on top.

Importing the package has no side effects: the number of BLAS threads is chosen by the entry
points (:mod:`vivride_ros.blas`).
"""

__version__ = "0.1.0"
