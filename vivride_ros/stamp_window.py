"""Whether sample stamps are plausible for their receive time (pure, no ROS).

A message stamped far from when it was received (the node clock live, the log time offline)
is refused and counted: a sensor clock years off, a stamp of 0, a replayed message. The window
is ``[received - past_s, received + future_s]`` (the node's ``stamp_past_tolerance_s`` and
``stamp_future_tolerance_s``); the stamps are judged once corrected for the sensor's clock
offset (:mod:`vivride_ros.clock`). One rule for one message (:func:`stamps_plausible`) and for
many (:func:`plausible_many`), used by every ingest path of the pipeline.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["stamps_plausible", "plausible_many"]


def stamps_plausible(first_s: float, last_s: float, received_s: float | None, past_s: float,
                     future_s: float) -> bool:
    """Whether stamps ``first_s``..``last_s`` (s) lie in the window around their receive time
    ``received_s`` (None or non-finite: not judged, True); non-finite stamps are not."""
    if received_s is None or not math.isfinite(received_s):
        return True
    return (math.isfinite(first_s) and math.isfinite(last_s)
            and received_s - past_s <= first_s and last_s <= received_s + future_s)


def plausible_many(t: np.ndarray, r: np.ndarray, past_s: float, future_s: float
                   ) -> np.ndarray | None:
    """:func:`stamps_plausible` of one-sample messages stamped ``t`` received at ``r`` (float
    arrays of equal length), each: where they are plausible, None when everywhere."""
    ok = ~np.isfinite(r) | ((t >= r - past_s) & (t <= r + future_s))
    return None if ok.all() else ok
