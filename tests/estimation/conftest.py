"""Fixtures of the estimation tests: the real Bergsoysund ambient recording (../shared/data)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

#: ../shared/data beside the project root (never copied into the project)
BERGSOYSUND = (Path(__file__).resolve().parents[3] / "shared" / "data"
               / "bergsoysund_2014-11-16_ambient_10hz.npz")


@pytest.fixture(scope="session")
def bergsoysund():
    """``(sensor names, positions_m (10, 3), vertical acceleration m/s^2 (13112, 10))`` of the
    real 10 Hz ambient record; its 6S/6N pair is all NaN."""
    if not BERGSOYSUND.exists():
        pytest.skip(f"real data not found at {BERGSOYSUND}")
    d = np.load(BERGSOYSUND)
    return [str(s) for s in d["sensor_names"]], d["positions_m"], d["accel_g"][:, :, 2] * 9.80665
