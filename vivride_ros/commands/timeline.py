"""Readable advisory timeline for `vivride replay` and `vivride demo`."""

from __future__ import annotations

import math
from typing import TextIO

from ..pipeline import PipelineOutput
from ..settings import Settings
from ..timefmt import TimeZone, iso_time, parse_timezone
from ..untrusted import printable

_SHORT: dict[str, str] = {}


def _fmt(x: float, spec: str) -> str:
    return format(x, spec) if math.isfinite(x) else "-"


class Timeline:
    """Prints one line per state or advisory change, and every ``every_s`` seconds otherwise.

    Columns: the recording's time (ISO 8601 in ``tz``, UTC by default) and the seconds since its
    start; the state, frequency (Hz) and antinode amplitude of the component
    the decision is about (m: its conservative amplitude of now, as the advisory used it; "new"
    for a component the tracker does not follow yet), else of the dominant track (its window
    estimate); per vehicle OVTV at the highest posted speed and MSI at the lowest (the limiting
    ends, from the last full update); the advisory in force and its reason.
    """

    def __init__(self, settings: Settings, out: TextIO, every_s: float = 60.0,
                 changes_only: bool = False, tz: TimeZone | None = None) -> None:
        self.settings = settings
        self.tz = tz or parse_timezone(None)
        self.out = out
        self.every_s = every_s
        self.changes_only = changes_only
        self._last_key: tuple | None = None
        self._last_print = -math.inf
        self._t0: float | None = None
        vehicles = settings["vehicles"]
        head = f"{'t [s]':>7} {'state':<9} {'f [Hz]':>6} {'A [m]':>6} "
        head += " ".join(f"{_SHORT.get(v, v)[:5] + ' OVTV/MSI':>15}" for v in vehicles)
        head += "  advisory"
        self._header = head
        self._printed_header = False

    @staticmethod
    def _governing(out: PipelineOutput) -> tuple[str, float, float] | None:
        """(state, frequency, conservative amplitude of now) of the component the decision is
        about, or None when it is about no component."""
        d = out.decision
        if d is None or not math.isfinite(d.frequency_hz) or not out.components:
            return None
        st = min(out.components, key=lambda c: abs(c.now.frequency_hz - d.frequency_hz))
        track = next((t for t in out.tracks if t.track_id == st.key), None)
        return (track.state_name if track is not None else "new", d.frequency_hz, d.amplitude_m)

    def step(self, out: PipelineOutput) -> None:
        if self._t0 is None:
            self._t0 = out.time_s
        dom = out.tracks[out.dominant_index] if out.dominant_index >= 0 else None
        gov = self._governing(out)
        state = gov[0] if gov is not None else (dom.state_name if dom is not None else "quiet")
        adv = out.advisory
        key = (state, None if adv is None else (adv.level, adv.min_speed_kmh, adv.max_speed_kmh),
               out.stale, out.blind)
        blind_changed = self._last_key is not None and self._last_key[3] != out.blind
        due = out.time_s - self._last_print >= self.every_s
        if key == self._last_key and (self.changes_only or not due):
            return
        if self.changes_only and not out.advisory_changed and not blind_changed:
            self._last_key = key
            return
        self._last_key = key
        self._last_print = out.time_s
        stamp = iso_time(out.time_s, self.tz)
        if not self._printed_header:
            print(f"{'time (' + self.tz.name + ')':<{len(stamp)}} " + self._header, file=self.out)
            self._printed_header = True
        t = out.time_s - self._t0
        if out.stale:
            state = "stale"
        if gov is not None:
            f, a = gov[1], gov[2]
        else:
            f = dom.frequency_hz if dom is not None else math.nan
            a = dom.amplitude_m if dom is not None else math.nan
        line = f"{stamp} {t:7.0f} {state:<9} {_fmt(f, '6.3f'):>6} {_fmt(a, '6.3f'):>6} "
        cells = []
        speeds_hi = self.settings["speed_max_kmh"]
        speeds_lo = self.settings["speed_min_kmh"]
        for v in self.settings["vehicles"]:
            rows = [r for r in out.comfort_rows if r.vehicle == v]
            hi = next((r for r in rows if abs(r.speed_kmh - speeds_hi) < 1e-6), None)
            lo = next((r for r in rows if abs(r.speed_kmh - speeds_lo) < 1e-6), None)
            if hi is None or lo is None:
                cells.append(f"{'-':>15}")
            else:
                cells.append(f"{hi.ovtv:7.3f}/{lo.msi_percent:5.2f}%")
        line += " ".join(cells)
        if adv is None:
            line += ("  (no advisory: blind to " + ", ".join(out.unobserved_modes) + ")"
                     if out.blind and out.evidence else "  (no advisory yet: warming up)")
        else:
            band = ""
            if adv.level.name == "SPEED_LIMIT":
                band = f" {adv.min_speed_kmh:.0f}-{adv.max_speed_kmh:.0f} km/h"
            held = " [held]" if out.decision is None else ""
            blind = " [blind]" if out.blind else ""
            line += f"  {adv.level.name}{band}{held}{blind}"
            if out.advisory_changed or blind_changed:
                line += f"  <- {printable(adv.reason)}"
        print(line, file=self.out)

    def summary(self, result) -> None:  # noqa: ANN001
        levels = " -> ".join(c.level for c in result.changes) or "no advisory"
        dur = result.end_s - result.start_s if math.isfinite(result.end_s) else 0.0
        span = (f" ({iso_time(result.start_s, self.tz)} to {iso_time(result.end_s, self.tz)})"
                if math.isfinite(result.end_s) else "")
        topics = [*result.input_topics, *getattr(result, "wind_topics", [])]
        print(f"\n{result.messages} messages on {', '.join(topics)} over {dur:.0f} s{span}; "
              f"advisories: {levels}", file=self.out)
