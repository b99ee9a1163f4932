"""`vivride replay --plot`: the picture an engineer wants after an event.

Panels: deck acceleration per sensor; spectrogram of the first sensor with the tracked
frequencies; antinode amplitude (the tracks' window estimates, and the amplitude of now of the
most critical component, with their uncertainty) against the closure limit 0.04/f;
OVTV at the highest and MSI at the lowest posted speed per vehicle against their limits; the
advisory level over time.
"""

from __future__ import annotations

import math
from collections import defaultdict
from pathlib import Path

import numpy as np

from ..bag.cdr_fast import CdrError, decode_acceleration_block, decode_imu
from ..bag.mcap_io import BagMessage
from ..pipeline import PipelineOutput
from ..settings import Settings

_MAX_POINTS = 200_000


class EventPlot:
    """Collects samples and step outputs during a replay, then draws one PNG."""

    def __init__(self, settings: Settings) -> None:
        self.settings = settings
        self.samples: dict[str, list[tuple[float, np.ndarray, float]]] = defaultdict(list)
        self.imu: dict[str, list[tuple[float, float]]] = defaultdict(list)
        self.steps: list[PipelineOutput] = []
        self._n = 0

    def message(self, msg: BagMessage) -> None:
        if self._n > _MAX_POINTS * 10:
            return
        try:
            if msg.type_name.endswith("AccelerationBlock"):
                b = decode_acceleration_block(msg.data)
                if "z" in b.axis_names:
                    z = b.samples[:, b.axis_names.index("z")]
                    self.samples[b.frame_id].append((b.stamp_ns * 1e-9, np.array(z), b.sample_rate_hz))
                    self._n += z.size
            else:
                m = decode_imu(msg.data)
                self.imu[m.frame_id].append((m.stamp_ns * 1e-9, m.az))
                self._n += 1
        except CdrError:
            pass

    def step(self, out: PipelineOutput) -> None:
        self.steps.append(out)

    def _series(self) -> dict[str, tuple[np.ndarray, np.ndarray, float]]:
        series = {}
        for sid, blocks in self.samples.items():
            t = np.concatenate([t0 + np.arange(z.size) / fs for t0, z, fs in blocks])
            z = np.concatenate([z for _, z, _ in blocks])
            series[sid] = (t, z, blocks[0][2])
        for sid, pts in self.imu.items():
            arr = np.array(pts)
            fs = 1.0 / np.median(np.diff(arr[:, 0])) if len(arr) > 1 else 1.0
            series[sid] = (arr[:, 0], arr[:, 1] - np.nanmean(arr[:, 1]), fs)
        return series

    def save(self, path: Path, result) -> None:  # noqa: ANN001
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        t0 = result.start_s if math.isfinite(result.start_s) else 0.0
        series = self._series()
        fig, ax = plt.subplots(5, 1, figsize=(12, 15), sharex=True)
        for sid, (t, z, _) in sorted(series.items()):
            ax[0].plot(t - t0, z, lw=0.3, label=sid)
        ax[0].set_ylabel("deck accel. [m/s²]")
        ax[0].legend(loc="upper right", fontsize=7, ncol=4)
        if series:
            sid = sorted(series)[0]
            t, z, fs = series[sid]
            z = np.nan_to_num(z - np.nanmean(z))
            nper = int(min(max(64, 60 * fs), z.size))
            if nper >= 64:
                from scipy.signal import spectrogram

                f, ts, sxx = spectrogram(z, fs=fs, nperseg=nper, noverlap=nper * 3 // 4)
                keep = f <= 1.0
                ax[1].pcolormesh(ts + (t[0] - t0), f[keep], 10 * np.log10(sxx[keep] + 1e-20),
                                 shading="auto", cmap="viridis")
        tracks: dict[int, list[tuple[float, float, float, float, int]]] = defaultdict(list)
        for out in self.steps:
            for tr in out.tracks:
                tracks[tr.track_id].append((out.time_s - t0, tr.frequency_hz, tr.amplitude_m,
                                            tr.amplitude_std_m, tr.state))
        for tid, pts in tracks.items():
            a = np.array(pts)
            active = a[:, 4] > 0
            if active.any():  # tracks that were ever VIV: coloured, labelled, with +-2 sigma
                ax[1].plot(a[:, 0], a[:, 1], ".", ms=2, color="w")
                ax[2].plot(a[:, 0], a[:, 2], lw=1.2, label=f"track {tid} (VIV)")
                ax[2].fill_between(a[:, 0], a[:, 2] - 2 * a[:, 3], a[:, 2] + 2 * a[:, 3], alpha=0.2)
            else:
                ax[1].plot(a[:, 0], a[:, 1], ".", ms=1, color="0.6")
                ax[2].plot(a[:, 0], a[:, 2], lw=0.5, color="0.6")
        ax[1].set_ylabel("frequency [Hz]")
        ax[1].set_title(f"spectrogram of {sorted(series)[0] if series else '-'} with tracked modes", fontsize=9)
        ts = np.array([o.time_s - t0 for o in self.steps])
        # the amplitude the advisory acts on: the largest component's amplitude of now
        now = [max(o.components, key=lambda c: c.criticality, default=None) for o in self.steps]
        a_now = np.array([c.now.amplitude_m if c is not None else math.nan for c in now])
        s_now = np.array([c.now.amplitude_std_m if c is not None else math.nan for c in now])
        ax[2].plot(ts, a_now, "r", lw=0.8, label="amplitude of now (most critical component)")
        ax[2].fill_between(ts, a_now - 2 * s_now, a_now + 2 * s_now, color="r", alpha=0.15)
        close = [o.advisory.closure_amplitude_m if o.advisory is not None else math.nan for o in self.steps]
        ax[2].plot(ts, close, "k--", lw=1, label="closure limit 0.04/f")
        ax[2].set_ylabel("antinode amplitude [m]")
        ax[2].legend(loc="upper right", fontsize=7)
        vmax, vmin = self.settings["speed_max_kmh"], self.settings["speed_min_kmh"]
        ax3b = ax[3].twinx()
        for v in self.settings["vehicles"]:
            o = [next((r.ovtv for r in s.comfort_rows if r.vehicle == v and abs(r.speed_kmh - vmax) < 1e-6), math.nan)
                 for s in self.steps]
            m = [next((r.msi_percent for r in s.comfort_rows if r.vehicle == v and abs(r.speed_kmh - vmin) < 1e-6), math.nan)
                 for s in self.steps]
            ax[3].plot(ts, o, lw=1, label=f"{v} OVTV @{vmax:g} km/h")
            ax3b.plot(ts, m, lw=1, ls=":", label=f"{v} MSI @{vmin:g} km/h")
        ax[3].axhline(self.settings["ovtv_limit"], color="r", lw=0.8)
        ax3b.axhline(self.settings["msi_limit_percent"], color="m", lw=0.8, ls=":")
        ax[3].set_ylabel("OVTV [m/s²] (solid)")
        ax3b.set_ylabel("MSI [%] (dotted)")
        ax[3].legend(loc="upper left", fontsize=7)
        lv = [o.advisory.level if o.advisory is not None else math.nan for o in self.steps]
        ax[4].step(ts, lv, where="post")
        ax[4].set_yticks([0, 1, 2], ["NORMAL", "SPEED_LIMIT", "CLOSURE"])
        ax[4].set_xlabel("recording time [s]")
        ax[4].set_ylim(-0.3, 2.3)
        fig.suptitle(f"vivride replay: {', '.join(result.input_topics)}")
        fig.subplots_adjust(left=0.08, right=0.92, top=0.95, bottom=0.05, hspace=0.15)
        fig.savefig(path, dpi=90)
        plt.close(fig)
