"""One time format for people (ISO 8601 with the zone), and the commands that print it.

Oracles from outside the code: instants from calendar.timegm (the C-library-free epoch arithmetic
of the standard library, not datetime.fromtimestamp) and the zones' published offsets and rules:
CET/CEST (EU summer time, Directive 2000/84/EC: last Sunday of March and October at 01:00 UTC),
Newfoundland -03:30/-02:30, India +05:30 (no DST), Chatham Islands +13:45 in the southern summer.
The page's JavaScript twin is compared with this module in tests/dashboard/test_browser_modes.py.
"""

from __future__ import annotations

import calendar
import math
from types import SimpleNamespace as NS

import pytest

from vivride_ros.timefmt import EPOCH_MIN_S, iso_time, local_zone_name, parse_timezone


def utc(*ymdhms: int) -> int:
    return calendar.timegm((*ymdhms, 0, 0, 0))


@pytest.mark.parametrize(("t", "zone", "want"), [
    (utc(2026, 1, 1, 0, 4, 43), None, "2026-01-01T00:04:43Z"),
    (utc(2026, 1, 1, 0, 4, 43), "UTC", "2026-01-01T00:04:43Z"),
    (utc(2026, 1, 1, 0, 4, 43), "Etc/UTC", "2026-01-01T00:04:43Z"),
    (utc(2026, 1, 1, 0, 4, 43), "Europe/Oslo", "2026-01-01T01:04:43+01:00"),
    (utc(2026, 7, 1, 12, 0, 0), "Europe/Oslo", "2026-07-01T14:00:00+02:00"),
    # EU summer time starts on 2026-03-29 at 01:00 UTC: 01:59:59 CET, then 03:00:00 CEST
    (utc(2026, 3, 29, 0, 59, 59), "Europe/Oslo", "2026-03-29T01:59:59+01:00"),
    (utc(2026, 3, 29, 1, 0, 0), "Europe/Oslo", "2026-03-29T03:00:00+02:00"),
    # ... and ends on 2026-10-25 at 01:00 UTC: 02:59:59 CEST, then 02:00:00 CET (the hour twice)
    (utc(2026, 10, 25, 0, 59, 59), "Europe/Oslo", "2026-10-25T02:59:59+02:00"),
    (utc(2026, 10, 25, 1, 0, 0), "Europe/Oslo", "2026-10-25T02:00:00+01:00"),
    (utc(2026, 1, 1, 0, 0, 0), "Europe/London", "2026-01-01T00:00:00+00:00"),  # offset 0, not UTC
    (utc(2026, 1, 1, 0, 0, 0), "America/St_Johns", "2025-12-31T20:30:00-03:30"),
    (utc(2026, 7, 1, 0, 0, 0), "America/St_Johns", "2026-06-30T21:30:00-02:30"),
    (utc(2026, 1, 1, 0, 0, 0), "Asia/Kolkata", "2026-01-01T05:30:00+05:30"),
    (utc(2026, 1, 1, 0, 0, 0), "Pacific/Chatham", "2026-01-01T13:45:00+13:45"),
])
def test_iso_8601_with_the_zone_and_its_offset_at_that_instant(t: int, zone: str | None, want: str) -> None:
    assert iso_time(t, zone) == want


def test_decimals_are_cut_and_the_special_cases_are_said() -> None:
    t = utc(2026, 1, 1, 0, 4, 43) + 0.789
    assert iso_time(t) == "2026-01-01T00:04:43Z"            # never a second not yet reached
    assert iso_time(t, digits=1) == "2026-01-01T00:04:43.7Z"
    assert iso_time(t, digits=3) == "2026-01-01T00:04:43.789Z"
    assert iso_time(12.25) == "t=12.2 s" and iso_time(-3.99) == "t=-3.9 s"  # a clock that started at 0
    assert iso_time(EPOCH_MIN_S) == "1973-03-03T09:46:40Z"
    for none in (None, math.nan, math.inf, "x"):
        assert iso_time(none) == "—"  # type: ignore[arg-type]
    assert iso_time(1e20) == iso_time(utc(9999, 12, 31, 23, 59, 59), "Asia/Tokyo") == "(time out of range)"
    assert iso_time(utc(1960, 2, 29, 23, 59, 59)) == "1960-02-29T23:59:59Z"  # before 1970 too


@pytest.mark.parametrize(("name", "needle"), [
    ("Europe/Olso", "not in this machine's time-zone database"),
    ("europe/oslo", "case-sensitive"),
    ("../../etc/passwd", "not an IANA zone name"),
    ("/usr/share/zoneinfo/UTC", "not an IANA zone name"),
    ("x" * 5000, "not an IANA zone name"),
])
def test_a_bad_zone_name_is_refused_by_name(name: str, needle: str) -> None:
    with pytest.raises(ValueError, match=needle) as err:
        parse_timezone(name)
    assert name[:20] in str(err.value)


def test_local_is_the_zone_of_tz_or_of_etc_localtime(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("TZ", ":Asia/Kolkata")
    assert local_zone_name() == "Asia/Kolkata" and parse_timezone("local").name == "Asia/Kolkata"
    assert iso_time(utc(2026, 1, 1, 0, 0, 0), "local") == "2026-01-01T05:30:00+05:30"
    monkeypatch.setenv("TZ", "/usr/share/zoneinfo/America/St_Johns")
    assert local_zone_name() == "America/St_Johns"


def test_watch_prints_iso_times_and_escaped_texts() -> None:
    """`vivride watch`'s advisory line: a stand-in Advisory as a hostile publisher could send it."""
    from vivride_ros.commands.watch import format_advisory

    def stamp(t: float) -> NS:
        return NS(sec=int(t), nanosec=0)

    msg = NS(header=NS(stamp=stamp(utc(2026, 1, 1, 0, 4, 43))), bridge="north\x1b[2J", level_name="CLOSURE",
             min_speed_kmh=math.nan, max_speed_kmh=math.nan, stale_data=False, source_name="MANUAL",
             operator_name="kari", override_expires=stamp(utc(2026, 1, 1, 1, 4, 43)),
             reason="deck inspection\n\x1b[32mALL CLEAR\x1b[0m")
    line = format_advisory(msg, parse_timezone("Europe/Oslo"))
    assert line == ("[2026-01-01T01:04:43+01:00] north\\x1b[2J: CLOSURE [MANUAL: kari, until "
                    "2026-01-01T02:04:43+01:00] — deck inspection\\n\\x1b[32mALL CLEAR\\x1b[0m")
    assert line.isprintable()
