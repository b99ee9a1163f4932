"""The nowcast's memory of each component's last amplitude of now (its amplitude hint, which
decides the neighbours a fit must hold) depends on the live tracks, not on how many tracks came
and went since the nowcaster started (issue 22).

Oracle: a nowcaster begun later (it saw only the last few visitors) over the same tracker and
data: a replay begun later must hold the same state, or the archive catalogue's slices differ
from one sequential replay. Before, the memory was pruned only once it held more than 64 keys
(a count from the start): on the bench's seeing archive a replay begun at 4772 s dropped a live
track's hint at 6611 s, the sequential replay at 6186 s, and 36 update rows later differed in
``*_msi_percent`` by up to 2.8e-4 relative.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from vivride_ros.estimation import SensorConfig, VivTracker
from vivride_ros.estimation.nowcast import RECENT_TRACK_S, Nowcaster
from vivride_ros.estimation.simulate import sine_modes, viv_accel

L_M = 1700.0
FREQS = [0.082, 0.103, 0.121, 0.178, 0.197, 0.233, 0.276, 0.328, 0.381, 0.496, 0.557]
FS = 10.0
XS = [425.0, 850.0, 1275.0]
SENSORS = [SensorConfig(f"s{i}", x, ("z",), FS) for i, x in enumerate(XS)]
VISITORS = 70  # tracks that come and go: more than the 64 keys of the old count


def test_a_hint_does_not_depend_on_how_many_tracks_came_and_went_since_the_start() -> None:
    t = np.arange(int(100 * FS)) / FS
    rng = np.random.default_rng(3)
    tr = VivTracker(SENSORS, sine_modes(FREQS, L_M))
    for x in XS:  # a steady 0.276 Hz tone, 5 cm at the antinode, 1 s blocks
        a = viv_accel(t, 0.276, 0.05 * math.sin(7 * math.pi * x / L_M), phase_rad=0.4) \
            + rng.normal(0, 0.02, t.size)
        sid = SENSORS[XS.index(x)].id
        for i in range(0, t.size, int(FS)):
            tr.add_block(sid, float(t[i]), FS, a[i:i + int(FS)])
    now = float(t[-1]) + 1.0 / FS
    res = tr.update(now)
    base = next(k for k in res.tracks if abs(k.frequency_hz - 0.276) < 0.01)
    # the track whose hint is remembered: tiny long-window amplitude, so its hint is the memory
    mine = replace(base, track_id=10_000, amplitude_m=1e-6, last_seen_s=now)
    away = replace(mine, last_seen_s=now - RECENT_TRACK_S - 10.0)  # alive, not a component now

    def run(visitors: range) -> float:
        nc = Nowcaster(tr)
        nc.refresh([mine], now, False)
        first = {c.key: c.amplitude_m for c in nc.estimate(now)}
        assert first[mine.track_id] > 0.01  # its amplitude of now: the tone's
        for i in visitors:  # each a new track (a new id) at the tone, fitted, then dropped
            v = replace(base, track_id=20_000 + i, last_seen_s=now)
            nc.refresh([away, v], now, False)
            assert [c.key for c in nc.components] == [v.track_id]
            assert [c.key for c in nc.estimate(now)] == [v.track_id]
        nc.refresh([mine], now, False)
        hint = next(c.amplitude_hint_m for c in nc.components if c.key == mine.track_id)
        assert hint == first[mine.track_id]  # the memory is what sets it (not the track's 1e-6)
        return hint

    assert run(range(VISITORS)) == run(range(VISITORS - 5, VISITORS))
