"""The anemometers' pending messages decoded and judged together, in one pass for all (pure).

At a full update every anemometer holds the messages that came since the last one (the node's
one by one, ``vivride replay``'s in runs): 4 anemometers at 20 Hz and a 5 s update give 100 of
each, usually all of one type and one length. Taken anemometer by anemometer, each costs some
40 small array operations whatever its count (issue 25: most of the wind branch's cost in a
replay). :func:`flush_joint` takes them all at once:

* the messages of every anemometer, in arrival order, as one (n, length) array of rows, decoded
  by :func:`~vivride_ros.bag.cdr_fast.decode_stamped_vector_rows` (one check of every row);
* each anemometer's clock fed its own messages in their order and its stamps corrected
  (``WindInput._corrected``: one estimate per anemometer, as before; the bins of all found at
  once, :func:`~vivride_ros.clock.take_each`);
* when every message is clean -- its corrected stamp inside the stamp window around its receive
  time, its components finite and within the plausible bound, its stamp at least
  ``1 / MAX_WIND_RATE_HZ`` after the one before it of its anemometer (the first after its ring's
  newest) -- the messages are rotated to east/north/up with one set of array operations and each
  anemometer's run appended to its ring.

Anything else is handed to each anemometer's own path, which judges every message on its own:
a row that is not a good message sends every anemometer's rows to ``WindInput._decode`` (the
rows decoder again, then the per-message decoder for the one that failed), a message that is
not clean sends each anemometer's corrected stamps to ``WindInput._judge``. Either way every
counter, stamp and sample is what :meth:`WindInput._flush` per anemometer gives (the same
operations on the same numbers: ``tests/wind/test_wind_joint.py``).
"""

from __future__ import annotations

import math
from itertools import accumulate
from typing import TYPE_CHECKING, Any

import numpy as np

from ..bag.cdr_fast import decode_stamped_vector_rows
from ..clock import take_each
from .stats import moment_rows, rotated, spacing_of, spacing_rows

if TYPE_CHECKING:
    from .ingest import Anemometer, WindInput

#: The message types whose rows the joint path decodes (the short names).
_JOINT_TYPES = ("Vector3Stamped", "TwistStamped")


def _gather(ready: list[Anemometer]) -> tuple[str, int, list[Any], list[Any], list[int]] | None:
    """The pending messages of ``ready`` as one run: (type, length, the messages' bytes-like
    parts in order, their receive times' parts, each anemometer's count), or None when they are
    not all of one type and one length."""
    what: str | None = None
    size = -1
    parts: list[Any] = []
    times: list[Any] = []
    counts: list[int] = []
    for a in ready:
        n = 0
        singles: list[float] = []
        for d, r, type_name in a.pending:
            if what is None:
                what = type_name
            elif type_name != what:
                return None
            if type(d) is bytes:
                if size < 0:
                    size = len(d)
                elif len(d) != size:
                    return None
                parts.append(d)
                singles.append(r)
                n += 1
                continue
            if singles:
                times.append(np.array(singles, dtype=float))
                singles = []
            if isinstance(d, np.ndarray):
                if d.ndim != 2 or d.dtype != np.uint8 or (size >= 0 and d.shape[1] != size):
                    return None
                size = d.shape[1]
                parts.append(np.ascontiguousarray(d))
            else:
                lengths = set(map(len, d))
                if size >= 0:
                    lengths.add(size)
                if len(lengths) != 1:
                    return None
                (size,) = lengths
                parts.extend(d)
            times.append(np.asarray(r, dtype=float).reshape(-1))
            n += len(d)
        if singles:
            times.append(np.array(singles, dtype=float))
        counts.append(n)
    if what is None or size <= 0:
        return None
    return what, size, parts, times, counts


def flush_joint(inp: WindInput, ready: list[Anemometer], max_component_mps: float) -> bool:
    """Decode and judge the pending messages of the anemometers ``ready`` of ``inp`` at once
    (module docstring); False (nothing done) when they are not all of one type of
    ``_JOINT_TYPES`` and one length: the caller then flushes each on its own.
    ``max_component_mps``: the plausible bound of a velocity component, m/s."""
    got = _gather(ready)
    if got is None:
        return False
    what, size, parts, times, counts = got
    short = what.rsplit("/", 1)[-1]
    if short not in _JOINT_TYPES:
        return False
    rows = np.frombuffer(b"".join(parts), dtype=np.uint8).reshape(-1, size)
    r = times[0] if len(times) == 1 else np.concatenate(times)
    ends = list(accumulate(counts))
    spans = list(zip([0, *ends[:-1]], ends))
    for a in ready:
        a.pending, a.pending_n = [], 0
    fast = decode_stamped_vector_rows(rows, short)  # every row a good message
    if fast is None:  # (each anemometer's rows judged on their own)
        for a, (i, j) in zip(ready, spans):
            inp._decode(a, rows[i:j], r[i:j], what)
        return True
    t = fast[0].astype(np.float64) * 1e-9
    v = fast[1]
    for a, (i, j) in zip(ready, spans):
        a.counters.messages += j - i
    # each anemometer's clock fed its messages, its stamps corrected (WindInput._corrected)
    ids = [a.config.id for a in ready]
    t = t - take_each([inp.clocks[k] for k in ids], ids, spans, r, t - r)
    # clean: every stamp in its window, every component plausible, every stamp in order
    d = t - r
    prev = np.empty_like(t)
    prev[1:] = t[:-1]
    for a, (i, _j) in zip(ready, spans):
        newest = a.ring.newest_s
        prev[i] = -math.inf if newest is None else newest
    if not (((d >= -inp.past_s) & (d <= inp.future_s)).all()
            and (np.abs(v) <= max_component_mps).all()
            and (t - prev >= inp._min_dt).all()):
        for a, (i, j) in zip(ready, spans):
            inp._judge(a, t[i:j], v[i:j], r[i:j])
        return True
    # east/north/up (stats.earth_components: each anemometer's azimuth) and their products
    angles = [math.radians(a.config.azimuth_deg) for a in ready]
    s = np.repeat(np.array([math.sin(x) for x in angles]), counts)
    c = np.repeat(np.array([math.cos(x) for x in angles]), counts)
    vals = moment_rows(*rotated(v[:, 0], v[:, 1], v[:, 2], s, c))
    # the rings' prefix sums of the new samples and their spacing (WindRing.append), for all at
    # once where every anemometer has as many (the usual), else each on its own
    m, n = len(ready), counts[0]
    if counts == [n] * m:
        sums = np.cumsum(vals.reshape(6, m, n), axis=2).reshape(6, -1)
        spacing = spacing_rows(t.reshape(m, n)) if n >= 3 else [math.nan] * m
    else:
        sums = np.empty_like(vals)
        for i, j in spans:
            np.cumsum(vals[:, i:j], axis=1, out=sums[:, i:j])
        spacing = [spacing_of(t[i:j]) if j - i >= 3 else math.nan for i, j in spans]
    for a, (i, j), sp in zip(ready, spans, spacing):
        if j - i > a.ring.capacity:
            a.ring.append(t[i:j], vals[0, i:j], vals[1, i:j], vals[2, i:j])
        else:
            a.ring.append_moments(t[i:j], vals[:, i:j], sums[:, i:j], sp)
        a.counters.samples += j - i
    return True
