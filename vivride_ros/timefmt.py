"""One time format for people: ISO 8601 with the zone (UTC by default).

Every command that prints a time for a person (``watch``, ``override``, ``replay``'s timeline and
warnings, the node's log and /diagnostics texts) and the dashboard (its text and its plot axes)
use :func:`iso_time`; the dashboard's page has a JavaScript twin (``isoTime`` in
``dashboard/static/app.js``) that gives the same text for the same time and zone (a browser test
compares them). JSON keeps the numbers (seconds since the Unix epoch) and adds these strings
where a person reads them.

The format (ISO 8601-1:2019 extended format, complete representation):

* ``2026-01-01T00:04:43Z`` in UTC, ``2026-01-01T01:04:43+01:00`` in another zone (the offset of
  that instant in that zone, daylight saving included; ``+00:00`` for a zone that is not UTC but
  at offset 0, e.g. Europe/London in winter; ``±HH:MM:SS`` for the rare historical offsets with
  seconds);
* ``digits`` decimals of the second, cut (not rounded: a time never shows a second it has not
  reached);
* a time of less than :data:`EPOCH_MIN_S` in magnitude is not a calendar time but a clock that
  started near zero (a recording or simulation without a date): ``t=12.3 s`` (cut to 0.1 s);
* a time outside the years 1-9999 as ``(time out of range)``; no time (None, NaN, inf) as ``—``.

The page and this module agree for the years 1583-9999 (before, browsers count days in the Julian
calendar, Python in the proleptic Gregorian one).

Zones are IANA names (``Europe/Oslo``) read with :mod:`zoneinfo` from the system's time-zone
database; ``local`` is this machine's zone (TZ, else /etc/localtime).
"""

from __future__ import annotations

import math
import os
import re
from datetime import datetime, timedelta, timezone, tzinfo
from functools import lru_cache
from pathlib import Path

__all__ = ["EPOCH_MIN_S", "UTC_NAME", "TimeZone", "iso_time", "local_zone_name", "parse_timezone"]

#: Times of smaller magnitude (s; 1973-03-03) are shown as seconds of a clock that started at 0.
EPOCH_MIN_S = 1e8
#: The name of UTC, and the names taken as UTC.
UTC_NAME = "UTC"
_UTC_ALIASES = frozenset({"utc", "z", "zulu", "etc/utc", "etc/uct", "uct", "etc/zulu", "universal",
                          "etc/universal", "gmt0"})
#: The time span ISO 8601 text is given for (0001-01-01T00:00:00Z .. 9999-12-31T23:59:59Z), s.
_FIRST_S, _LAST_S = -62135596800.0, 253402300799.0
_ZONE_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_+\-]*(/[A-Za-z0-9_+\-]+){0,3}$")
_NO_TIME = "—"
_OUT_OF_RANGE = "(time out of range)"


class TimeZone:
    """A named zone: ``name`` (an IANA name, or :data:`UTC_NAME`) and its ``tzinfo``."""

    __slots__ = ("name", "tzinfo")

    def __init__(self, name: str, tz: tzinfo) -> None:
        self.name = name
        self.tzinfo = tz

    @property
    def is_utc(self) -> bool:
        return self.name == UTC_NAME

    def __repr__(self) -> str:
        return f"TimeZone({self.name!r})"


UTC = TimeZone(UTC_NAME, timezone.utc)


def local_zone_name() -> str | None:
    """The IANA name of this machine's zone (from TZ, else the /etc/localtime link), or None."""
    tz = os.environ.get("TZ", "").lstrip(":").strip()
    if tz:
        if tz.startswith("/"):
            tz = _zone_key_of_path(tz) or ""
        return tz or None
    return _zone_key_of_path("/etc/localtime")


def _zone_key_of_path(path: str) -> str | None:
    try:
        real = Path(path).resolve(strict=True)
    except (OSError, RuntimeError):
        return None
    parts = real.parts
    if "zoneinfo" not in parts:
        return None
    key = "/".join(parts[len(parts) - parts[::-1].index("zoneinfo"):])
    return key or None


def parse_timezone(name: str | None) -> TimeZone:
    """The zone named ``name``: None, "" or a name of UTC -> UTC; "local" -> this machine's zone;
    else an IANA name. Raises ValueError with a message that names the zone."""
    text = (name or "").strip() if isinstance(name, str) or name is None else str(name)
    if text.lower() == "local":
        local = local_zone_name()
        if local is None:
            raise ValueError("this machine's time zone has no IANA name (neither TZ nor the "
                             "/etc/localtime link names a file in a zoneinfo directory): give "
                             "the zone by name, e.g. Europe/Oslo")
        text = local
    return _named_zone(text)


@lru_cache(maxsize=64)
def _named_zone(text: str) -> TimeZone:
    if not text or text.lower() in _UTC_ALIASES:
        return UTC
    shown = text if len(text) <= 64 else text[:61] + "..."
    if len(text) > 64 or not _ZONE_NAME.match(text):
        raise ValueError(f"time zone {shown!r}: not an IANA zone name (e.g. UTC, Europe/Oslo, "
                         "America/New_York)")
    from zoneinfo import ZoneInfo, ZoneInfoNotFoundError, available_timezones

    if text not in available_timezones():
        raise ValueError(f"time zone {shown!r}: not in this machine's time-zone database "
                         "(zone names are case-sensitive, e.g. Europe/Oslo)")
    try:
        return TimeZone(text, ZoneInfo(text))
    except (ZoneInfoNotFoundError, ValueError, OSError) as exc:
        raise ValueError(f"time zone {shown!r}: cannot be read ({exc})") from None


def _offset(delta: timedelta | None) -> str:
    secs = int((delta or timedelta(0)).total_seconds())
    sign = "-" if secs < 0 else "+"
    secs = abs(secs)
    text = f"{sign}{secs // 3600:02d}:{secs % 3600 // 60:02d}"
    return text + (f":{secs % 60:02d}" if secs % 60 else "")


def iso_time(t_unix_s: float | None, tz: TimeZone | str | None = None, digits: int = 0) -> str:
    """``t_unix_s`` (seconds since 1970-01-01T00:00:00Z) as ISO 8601 text in zone ``tz``
    (a :class:`TimeZone`, a name for :func:`parse_timezone`, or None: UTC) with ``digits``
    (0-3) decimals of the second, cut. See the module docstring for the special cases; never
    raises for any float."""
    zone = tz if isinstance(tz, TimeZone) else parse_timezone(tz)
    if t_unix_s is None or isinstance(t_unix_s, bool):
        return _NO_TIME
    try:
        t = float(t_unix_s)
    except (TypeError, ValueError):
        return _NO_TIME
    if not math.isfinite(t):
        return _NO_TIME
    if abs(t) < EPOCH_MIN_S:
        q = int(t * 10)  # cut towards zero, as the page does
        return f"t={'-' if q < 0 else ''}{abs(q) // 10}.{abs(q) % 10} s"
    if not _FIRST_S <= t <= _LAST_S:
        return _OUT_OF_RANGE
    digits = min(max(int(digits), 0), 3)
    scale = 10 ** digits
    q = math.floor(t * scale)
    whole, frac = divmod(q, scale)
    try:
        d = datetime.fromtimestamp(whole, zone.tzinfo)
    except (OverflowError, OSError, ValueError):  # a local year beyond 9999 at the very end
        return _OUT_OF_RANGE
    text = (f"{d.year:04d}-{d.month:02d}-{d.day:02d}T{d.hour:02d}:{d.minute:02d}:{d.second:02d}"
            + (f".{frac:0{digits}d}" if digits else ""))
    return text + ("Z" if zone.is_utc else _offset(d.utcoffset()))
