"""The paper's parameter study, reproducible with ``vivride study --out DIR`` (issue 4).

Writes, from the deterministic expected-comfort evaluation (no seed noise):

* ``fig8_ovtv_vs_speed.png`` / ``fig10_msi_vs_speed.png`` -- OVTV and MSI against speed for road
  classes A-C, without VIV and with VIV (0.328 Hz, 0.1 m), the four vehicles;
* ``fig9_ovtv_vs_viv.png`` / ``fig11_msi_vs_viv.png`` -- against VIV amplitude for every VIV
  frequency of the bridge, the four vehicles (80 km/h class A for OVTV, 40 km/h class A for MSI);
* ``table5.csv|md`` -- amplitude at which OVTV = 0.315 m/s^2 at 80 km/h on class A;
* ``table6.csv|md`` -- amplitude at which MSI = 1..10 % at 40 km/h on class A;
  both with the paper's values beside ours and the ratio ours / paper;
* ``README.md`` -- the assumptions behind the differences.

Because the model is linear, each limit amplitude is closed-form:
``A = sqrt((limit^2 - road^2) / viv_unit^2)``, undefined (no amplitude reaches the limit from
below) when the road part alone exceeds it.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .bridge import Bridge, load_bridge
from .conventions import PAPER, Conventions
from .deterministic import expected_comfort
from .vehicles import Vehicle, load_vehicles

VEHICLES = ("sedan", "truck", "van", "bus")
#: The paper's Table 5 (m): amplitude for OVTV = 0.315 m/s^2, 80 km/h, class A.
PAPER_TABLE5 = {
    0.233: (0.79, 1.45, 0.76, 1.58),
    0.276: (0.25, 0.41, 0.25, 0.45),
    0.328: (0.15, 0.21, 0.15, 0.22),
    0.381: (0.12, 0.15, 0.11, 0.15),
    0.496: (0.07, 0.07, 0.07, 0.06),
    0.557: (0.06, 0.06, 0.05, 0.05),
}
#: The paper's Table 6 (m): amplitude for MSI = 1 % (minimum over the vehicles), 40 km/h, class A.
PAPER_TABLE6_1PCT = {
    0.082: 2.18, 0.103: 1.22, 0.121: 0.59, 0.178: 0.22, 0.197: 0.22, 0.233: 0.16,
    0.276: 0.12, 0.328: 0.10, 0.381: 0.09, 0.496: 0.09, 0.557: 0.12,
}
OVTV_LIMIT_MS2 = 0.315
MSI_LEVELS_PERCENT = tuple(range(1, 11))


@dataclass(frozen=True)
class Parts:
    """Road (class A) and unit-amplitude VIV parts of OVTV (m/s^2) and MSDV (m/s^1.5)."""

    ovtv_road: float
    ovtv_viv_unit: float
    msdv_road: float
    msdv_viv_unit: float

    def ovtv(self, class_scale: float, amp_m: float) -> float:
        return math.sqrt(class_scale * self.ovtv_road**2 + amp_m**2 * self.ovtv_viv_unit**2)

    def msdv(self, class_scale: float, amp_m: float) -> float:
        return math.sqrt(class_scale * self.msdv_road**2 + amp_m**2 * self.msdv_viv_unit**2)


def parts(vehicle: Vehicle, bridge: Bridge, speed_kmh: float, freq_hz: float, conv: Conventions = PAPER) -> Parts:
    """Deterministic parts for one vehicle, speed and VIV frequency (nearest mode's shape)."""
    e = expected_comfort(vehicle, bridge, speed_kmh, "A", bridge.nearest_mode(freq_hz), freq_hz, 1.0, conv)
    return Parts(e.ovtv_road, e.ovtv_viv, e.msdv_road, e.msdv_viv)


def limit_amplitude(road: float, viv_unit: float, limit: float) -> float:
    """Amplitude (m) where sqrt(road^2 + A^2 viv_unit^2) = limit; NaN if road >= limit."""
    if road >= limit or viv_unit <= 0:
        return float("nan")
    return math.sqrt(limit**2 - road**2) / viv_unit


def table5(vehicles: dict[str, Vehicle], bridge: Bridge, conv: Conventions = PAPER) -> list[dict]:
    """Rows: frequency, per vehicle ours / paper / ratio, and the road-only OVTV."""
    rows = []
    for f, paper in PAPER_TABLE5.items():
        row: dict = {"freq_hz": f}
        for name, p in zip(VEHICLES, paper):
            pt = parts(vehicles[name], bridge, 80.0, f, conv)
            ours = limit_amplitude(pt.ovtv_road, pt.ovtv_viv_unit, OVTV_LIMIT_MS2)
            row[f"{name}_ours_m"] = ours
            row[f"{name}_paper_m"] = p
            row[f"{name}_ratio"] = ours / p
            row[f"{name}_road_ovtv_ms2"] = pt.ovtv_road
            row[f"{name}_viv_ovtv_per_m"] = pt.ovtv_viv_unit
        rows.append(row)
    return rows


def table6(vehicles: dict[str, Vehicle], bridge: Bridge, conv: Conventions = PAPER) -> list[dict]:
    """Rows: frequency, amplitude for MSI = 1..10 % (minimum over vehicles), the paper's 1 % value."""
    rows = []
    for f in bridge.mode_frequencies_hz:
        pts = {n: parts(vehicles[n], bridge, 40.0, float(f), conv) for n in VEHICLES}
        row: dict = {"freq_hz": float(f)}
        for level in MSI_LEVELS_PERCENT:
            target = level / conv.km
            amps = {n: limit_amplitude(p.msdv_road, p.msdv_viv_unit, target) for n, p in pts.items()}
            row[f"msi{level}_m"] = min(amps.values())
            if level == 1:
                row["msi1_critical_vehicle"] = min(amps, key=amps.get)
                for n in VEHICLES:
                    row[f"msi1_{n}_m"] = amps[n]
        paper = PAPER_TABLE6_1PCT.get(round(float(f), 3))
        row["msi1_paper_m"] = paper if paper is not None else float("nan")
        row["msi1_ratio"] = row["msi1_m"] / paper if paper else float("nan")
        rows.append(row)
    return rows


def _write_csv(path: Path, rows: list[dict]) -> None:
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.4g}" if isinstance(v, float) else v) for k, v in r.items()})


def _fmt(x: float) -> str:
    return "n/a" if isinstance(x, float) and math.isnan(x) else f"{x:.3g}"


def table5_markdown(rows: list[dict]) -> str:
    head = "| f (Hz) | " + " | ".join(f"{n} ours / paper (ratio)" for n in VEHICLES) + " |"
    lines = [
        "# Table 5 -- VIV amplitude (m) at which OVTV = 0.315 m/s^2 (80 km/h, road class A)", "",
        head, "|" + "---|" * (len(VEHICLES) + 1),
    ]
    for r in rows:
        cells = [f"{_fmt(r[f'{n}_ours_m'])} / {r[f'{n}_paper_m']:.2f} ({_fmt(r[f'{n}_ratio'])})" for n in VEHICLES]
        lines.append(f"| {r['freq_hz']:.3f} | " + " | ".join(cells) + " |")
    lines += ["", "Road-only OVTV at 80 km/h, class A (m/s^2): " + ", ".join(
        f"{n} {rows[0][f'{n}_road_ovtv_ms2']:.3f}" for n in VEHICLES), ""]
    return "\n".join(lines)


def table6_markdown(rows: list[dict]) -> str:
    lines = [
        "# Table 6 -- VIV amplitude (m) at which MSI reaches 1..10 % (40 km/h, road class A, "
        "minimum over the four vehicles)", "",
        "| f (Hz) | MSI 1 % ours | paper | ratio | critical vehicle | "
        + " | ".join(f"{k} %" for k in MSI_LEVELS_PERCENT[1:]) + " |",
        "|" + "---|" * (5 + len(MSI_LEVELS_PERCENT) - 1),
    ]
    for r in rows:
        rest = " | ".join(_fmt(r[f"msi{k}_m"]) for k in MSI_LEVELS_PERCENT[1:])
        lines.append(
            f"| {r['freq_hz']:.3f} | {_fmt(r['msi1_m'])} | {_fmt(r['msi1_paper_m'])} | "
            f"{_fmt(r['msi1_ratio'])} | {r['msi1_critical_vehicle']} | {rest} |"
        )
    return "\n".join(lines) + "\n"


def consistency_note(rows5: list[dict]) -> str:
    """Why some Table 5 entries cannot be reached (see the generated README)."""
    f0 = rows5[0]
    u = {n: f0[f"{n}_viv_ovtv_per_m"] for n in VEHICLES}
    spread = (max(u.values()) - min(u.values())) / np.mean(list(u.values()))
    paper_ratio = [r["truck_paper_m"] / r["sedan_paper_m"] for r in rows5]
    need = OVTV_LIMIT_MS2 * math.sqrt(1 - (r0 := rows5[0]["sedan_paper_m"] / rows5[0]["bus_paper_m"]) ** 2)
    return (
        f"At {f0['freq_hz']:.3f} Hz every vehicle rides rigidly on the deck (body modes >= 0.8 Hz): "
        f"the VIV part of OVTV per metre of amplitude is the same for the four vehicles within "
        f"{100 * spread:.0f} % (ours: " + ", ".join(f"{n} {u[n]:.3f}" for n in VEHICLES) + " m/s^2 per m). "
        "Then A_i = sqrt(0.315^2 - road_i^2) / u, and the ratio of two vehicles' limits depends only on "
        "their road parts -- the same at every frequency where both ride rigidly. The paper's truck/sedan "
        "ratio instead falls with frequency (" + ", ".join(f"{x:.2f}" for x in paper_ratio) + "), and its "
        f"bus/sedan ratio {1 / r0:.2f} at the lowest frequency would need the sedan's road-only OVTV to be at "
        f"least {need:.3f} m/s^2 with the bus's at zero, contradicting its own later rows. So the truck "
        "and bus entries at 0.233 Hz (and, less strongly, at 0.276 Hz) cannot be reached by a model "
        "consistent with the other rows.\n"
    )


README = """# The paper's parameter study (generated by `vivride study`)

All numbers come from the deterministic expected-comfort evaluation of the 13-DOF vehicle
(`vivride_ros.comfort.deterministic`): no random road, no seed noise.

Assumptions that make ours differ from the paper:

* **Bridge length and mode shapes** (config/bridge.yaml): a 1650 m span, sinusoidal modes with
  2, 1, 3, 4, 5, 6, 7, 8, 9, 11, 12 half-waves, normalised to 1 at the antinode. The exposure (MSDV)
  is the crossing time 1650 m / v; for a whole-span crossing the mean of psi^2 is 1/2 for any
  whole number of half-waves, so the shape matters little, the length a lot (MSI ~ sqrt(length)).
* **Seat kinematics**: the paper's eq. 33 (vertical at the body's CG); the seat-point option adds
  pitch and roll lever arms and raises the road-only OVTV considerably.
* **Coherence domain**: the paper's eq. 20 in temporal frequency at the crossing speed.
* **Road**: ISO 8608 with the filtered-white-noise shape (paper eq. 16) and a low cut-off chosen so
  that sigma equals ISO's class value (class A 3.81 mm); exact rear-wheel delay instead of Pade.
* **Axes and factors**: OVTV over seat x, y, z, roll, pitch, backrest x, z and floor z with the
  paper's rotational factors; MSI = MSDV / 3 over seat, floor and backrest vertical, seat roll
  and pitch.
* **VIV phase**: the VIV part is averaged exactly over the unknown phase of the deck motion.

"""


def _plots(out: Path, vehicles: dict[str, Vehicle], bridge: Bridge, conv: Conventions) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    speeds = np.arange(40.0, 80.0 + 1e-9, 5.0)
    f_viv, a_viv = 0.328, 0.1
    speed_parts = {n: [parts(vehicles[n], bridge, float(s), f_viv, conv) for s in speeds] for n in VEHICLES}
    written = []
    for fig_name, what, ylabel in (
        ("fig8_ovtv_vs_speed.png", "ovtv", "OVTV (m/s$^2$)"),
        ("fig10_msi_vs_speed.png", "msi", "MSI (%)"),
    ):
        fig, axs = plt.subplots(2, 2, figsize=(10, 7), sharex=True)
        for ax, n in zip(axs.flat, VEHICLES):
            for k, cls in enumerate("ABC"):
                scale = 4.0**k
                for amp, ls in ((0.0, "-"), (a_viv, "--")):
                    if what == "ovtv":
                        y = [p.ovtv(scale, amp) for p in speed_parts[n]]
                    else:
                        y = [conv.km * p.msdv(scale, amp) for p in speed_parts[n]]
                    ax.plot(speeds, y, ls, color=f"C{k}", label=f"class {cls}" + (f", VIV {a_viv} m" if amp else ""))
            ax.set_title(vehicles[n].label)
            ax.set_xlabel("speed (km/h)")
            ax.set_ylabel(ylabel)
            ax.grid(alpha=0.3)
        axs.flat[0].legend(fontsize=7)
        fig.suptitle(f"{ylabel} vs speed, without (solid) and with (dashed) VIV at {f_viv} Hz")
        fig.tight_layout()
        fig.savefig(out / fig_name, dpi=90)
        plt.close(fig)
        written.append(out / fig_name)
    amps = np.linspace(0.0, 0.5, 26)
    freqs = bridge.mode_frequencies_hz
    for fig_name, what, speed, ylabel in (
        ("fig9_ovtv_vs_viv.png", "ovtv", 80.0, "OVTV (m/s$^2$)"),
        ("fig11_msi_vs_viv.png", "msi", 40.0, "MSI (%)"),
    ):
        fig, axs = plt.subplots(2, 2, figsize=(10, 7), sharex=True)
        for ax, n in zip(axs.flat, VEHICLES):
            for k, f in enumerate(freqs):
                p = parts(vehicles[n], bridge, speed, float(f), conv)
                y = [p.ovtv(1.0, a) if what == "ovtv" else conv.km * p.msdv(1.0, a) for a in amps]
                ax.plot(amps, y, color=plt.cm.viridis(k / max(1, len(freqs) - 1)), label=f"{f:.3f} Hz")
            if what == "ovtv":
                ax.axhline(OVTV_LIMIT_MS2, color="k", lw=0.8, ls=":")
            ax.set_title(f"{vehicles[n].label}, {speed:.0f} km/h, class A")
            ax.set_xlabel("VIV amplitude (m)")
            ax.set_ylabel(ylabel)
            ax.grid(alpha=0.3)
        axs.flat[0].legend(fontsize=6, ncol=2)
        fig.tight_layout()
        fig.savefig(out / fig_name, dpi=90)
        plt.close(fig)
        written.append(out / fig_name)
    return written


def run_study(out_dir: str | Path, *, plots: bool = True, conv: Conventions = PAPER) -> list[Path]:
    """Write the study's figures, Table 5 / Table 6 (CSV + Markdown) and README into ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    vehicles = load_vehicles()
    missing = [n for n in VEHICLES if n not in vehicles]
    if missing:
        raise ValueError(f"the study needs the paper's vehicles; missing: {', '.join(missing)}")
    bridge = load_bridge()
    rows5 = table5(vehicles, bridge, conv)
    rows6 = table6(vehicles, bridge, conv)
    written = []
    _write_csv(out / "table5.csv", rows5)
    _write_csv(out / "table6.csv", rows6)
    (out / "table5.md").write_text(table5_markdown(rows5) + "\n" + consistency_note(rows5))
    (out / "table6.md").write_text(table6_markdown(rows6))
    (out / "README.md").write_text(README + "## Table 5 consistency\n\n" + consistency_note(rows5))
    written += [out / n for n in ("table5.csv", "table6.csv", "table5.md", "table6.md", "README.md")]
    if plots:
        written += _plots(out, vehicles, bridge, conv)
    return written
