"""rosbag2's sqlite3 storage: reading and writing ``.db3`` recordings (the default before Iron).

A recording is a directory (``metadata.yaml`` plus one ``.db3`` per split) or a bare ``.db3``.
Each file holds the tables ``topics`` (id, name, type, serialization_format, and from Foxy on
``offered_qos_profiles``, from Jazzy on ``type_description_hash``) and ``messages`` (id,
topic_id, timestamp, data: the CDR bytes); newer files also ``schema``, ``metadata`` and
``message_definitions``, which reading does not need. Legacy type names without ``/msg/`` are
normalised. sqlite3 stores one time per message (the receive time): it is both the log and the
publish time of :class:`~vivride_ros.bag.mcap_io.BagMessage`.

The functions have the signatures of the MCAP backend (:mod:`vivride_ros.bag.mcap_io`) so
:mod:`vivride_ros.bag.storage` serves both through one interface; the directory is resolved by the
same :func:`~vivride_ros.bag.mcap_io.bag_files`. Files are opened read-only (``immutable`` when
the directory is read-only and the file in WAL mode), so archives on read-only media open.

:class:`Sqlite3Writer` writes what ``ros2 bag record -s sqlite3`` (Jazzy) writes: a directory with
``<name>_0.db3`` (schema version 4) and ``metadata.yaml``.
"""

from __future__ import annotations

import os
import sqlite3
from collections.abc import Collection, Iterator, Sequence
from pathlib import Path
from urllib.parse import quote

from .mcap_io import (
    BagMessage,
    BagReadError,
    ChannelInfo,
    ReadReport,
    bag_files,
    check_write,
    normalize_type_name,
    schema_text,
    serialize,
    type_hash,
    type_name_of,
)
from .qos import StoredQos, dump_profiles
from .bagdir import BagPathError, open_storage_file
from .rosbag2_metadata import rosbag2_metadata

SQLITE_MAGIC = b"SQLite format 3\x00"
SUFFIXES = (".db3",)
#: Messages fetched from sqlite per round trip.
_FETCH = 4096


def is_sqlite(path: Path) -> bool:
    """True when ``path`` is a file starting with the sqlite3 magic bytes."""
    try:
        fd, _size = open_storage_file(path)  # regular files only: a FIFO would block
    except BagPathError:
        return False
    try:
        return os.read(fd, len(SQLITE_MAGIC)) == SQLITE_MAGIC
    except OSError:
        return False
    finally:
        os.close(fd)


class _Db:
    """One open ``.db3``: the connection and its topics table."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.name = str(path)
        try:
            fd, _size = open_storage_file(path)  # regular files only (a FIFO would block)
        except BagPathError as exc:
            raise BagReadError(str(exc)) from None
        os.close(fd)
        if not is_sqlite(path):
            raise BagReadError(f"{self.name}: not an sqlite3 file (it does not start with the "
                               "sqlite3 magic bytes)")
        self.conn = self._connect(path)
        try:
            tables = {r[0] for r in self.conn.execute(
                "SELECT name FROM sqlite_master WHERE type='table'")}
            if not {"topics", "messages"} <= tables:
                raise BagReadError(f"{self.name}: an sqlite3 file without rosbag2's topics and "
                                   f"messages tables (it has: {', '.join(sorted(tables)) or 'none'})")
            cols = {r[1] for r in self.conn.execute("PRAGMA table_info(topics)")}
            qos = "offered_qos_profiles" if "offered_qos_profiles" in cols else "''"
            digest = "type_description_hash" if "type_description_hash" in cols else "''"
            self.topics: dict[int, tuple[str, str, str, str, str]] = {
                int(r[0]): (str(r[1]), normalize_type_name(str(r[2])), str(r[3]), str(r[4] or ""),
                            str(r[5] or ""))
                for r in self.conn.execute(
                    f"SELECT id, name, type, serialization_format, {qos}, {digest} FROM topics "
                    "ORDER BY id")}
            self.definitions: set[str] = set()
            if "message_definitions" in tables:
                self.definitions = {normalize_type_name(str(r[0])) for r in self.conn.execute(
                    "SELECT topic_type FROM message_definitions WHERE encoded_message_definition != ''")}
        except sqlite3.DatabaseError as exc:
            self.close()
            raise BagReadError(f"{self.name}: not a readable rosbag2 sqlite3 file ({exc})") from None
        except BagReadError:
            self.close()
            raise

    @staticmethod
    def _connect(path: Path) -> sqlite3.Connection:
        uri = "file:" + quote(str(path.resolve()))
        # a reading generator may be finalised (and its connections closed) by the garbage
        # collector in another thread than the one that read it (a Dask worker's pool): the
        # read-only connection is never used by two threads at once, so it may be closed there
        try:
            conn = sqlite3.connect(uri + "?mode=ro", uri=True, check_same_thread=False)
            conn.execute("SELECT count(*) FROM sqlite_master").fetchone()
            return conn
        except sqlite3.OperationalError:
            # A WAL-mode file in a read-only directory cannot be opened "ro" (no -shm file can be
            # created); immutable reads it as it lies.
            conn = sqlite3.connect(uri + "?immutable=1", uri=True, check_same_thread=False)
            try:
                conn.execute("SELECT count(*) FROM sqlite_master").fetchone()
            except sqlite3.DatabaseError as exc:
                conn.close()
                raise BagReadError(f"{path}: cannot open as sqlite3 ({exc})") from None
            return conn
        except sqlite3.DatabaseError as exc:
            raise BagReadError(f"{path}: not a readable sqlite3 file ({exc})") from None

    def close(self) -> None:
        self.conn.close()


def _open_all(path: str | os.PathLike[str]) -> list[_Db]:
    dbs: list[_Db] = []
    try:
        for f in bag_files(path, SUFFIXES):
            dbs.append(_Db(f))
    except BagReadError:
        for db in dbs:
            db.close()
        raise
    return dbs


def _why(encoding: str) -> str:
    return "" if encoding == "cdr" else f"serialization format {encoding!r} is not CDR"


def list_channels(path: str | os.PathLike[str], report: ReadReport | None = None,
                  ) -> list[ChannelInfo]:
    """The topics of a recording with their message counts (summed over splits)."""
    merged: dict[str, ChannelInfo] = {}
    for db in _open_all(path):
        try:
            try:
                counts = dict(db.conn.execute(
                    "SELECT topic_id, COUNT(*) FROM messages GROUP BY topic_id").fetchall())
            except sqlite3.DatabaseError as exc:
                counts = {}
                _fault(db, report, exc, 0)
            for tid, (name, type_name, encoding, qos, digest) in db.topics.items():
                n = int(counts.get(tid, 0))
                seen = merged.get(name)
                if seen is not None:
                    merged[name] = ChannelInfo(**{**seen.__dict__,
                                                  "message_count": (seen.message_count or 0) + n})
                    continue
                why = _why(encoding)
                merged[name] = ChannelInfo(
                    topic=name, type_name=type_name, encoding=encoding, message_count=n,
                    schema_encoding="ros2msg" if type_name in db.definitions else "",
                    qos=qos, type_hash=digest, supported=not why, why=why)
        finally:
            db.close()
    return list(merged.values())


def _fault(db: _Db, report: ReadReport | None, exc: Exception, recovered: int) -> None:
    msg = (f"{db.name}: damaged ({exc}); recovered {recovered} messages before it")
    if report is not None:
        report.truncated = True
        report.error = report.error or msg
    else:
        import warnings

        from .mcap_io import BagReadWarning

        warnings.warn(msg, BagReadWarning, stacklevel=4)


def read_messages(path: str | os.PathLike[str], topics: Collection[str] | None = None,
                  report: ReadReport | None = None) -> Iterator[BagMessage]:
    """Yield the messages of a recording in time order (splits one after the other).

    Topics that are not CDR are skipped and named in ``report.skipped_channels``. A damaged file
    ends the read after every message before the fault, with ``report.truncated``/``error`` set.
    Raises :class:`BagReadError` (before the first message) when a file is not rosbag2 sqlite3.
    """
    dbs = _open_all(path)
    return _read_all(dbs, None if topics is None else set(topics), report)


def _read_all(dbs: list[_Db], topics: set[str] | None, report: ReadReport | None,
              ) -> Iterator[BagMessage]:
    rep = report if report is not None else ReadReport()
    try:
        for db in dbs:
            wanted: dict[int, tuple[str, str]] = {}
            for tid, (name, type_name, encoding, _q, _d) in db.topics.items():
                if topics is not None and name not in topics:
                    continue
                if why := _why(encoding):
                    rep.skipped_channels[name] = why
                    continue
                wanted[tid] = (name, type_name)
            if not wanted:
                continue
            ids = ",".join(str(i) for i in wanted)
            count = 0
            try:
                cur = db.conn.execute(
                    f"SELECT topic_id, timestamp, data FROM messages WHERE topic_id IN ({ids}) "
                    "ORDER BY timestamp, id")
                while rows := cur.fetchmany(_FETCH):
                    for tid, stamp, data in rows:
                        name, type_name = wanted[tid]
                        count += 1
                        rep.messages += 1
                        yield BagMessage(name, type_name, int(stamp), int(stamp), bytes(data))
            except sqlite3.DatabaseError as exc:
                _fault(db, report, exc, count)
                return
    finally:
        for db in dbs:
            db.close()


# --------------------------------------------------------------------------------------------
# Writing

_SCHEMA = (
    "CREATE TABLE schema(schema_version INTEGER PRIMARY KEY, ros_distro TEXT NOT NULL);"
    "CREATE TABLE metadata(id INTEGER PRIMARY KEY, metadata_version INTEGER NOT NULL, "
    "metadata TEXT NOT NULL);"
    "CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT NOT NULL, type TEXT NOT NULL, "
    "serialization_format TEXT NOT NULL, offered_qos_profiles TEXT NOT NULL, "
    "type_description_hash TEXT NOT NULL);"
    "CREATE TABLE message_definitions(id INTEGER PRIMARY KEY, topic_type TEXT NOT NULL, "
    "encoding TEXT NOT NULL, encoded_message_definition TEXT NOT NULL, "
    "type_description_hash TEXT NOT NULL);"
    "CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER NOT NULL, "
    "timestamp INTEGER NOT NULL, data BLOB NOT NULL);"
    "CREATE INDEX timestamp_idx ON messages (timestamp ASC);"
)
_DEFAULT_OFFER = StoredQos(history=1, depth=100)


class Sqlite3Writer:
    """Write a rosbag2 sqlite3 recording: the directory ``path`` with ``<name>_0.db3`` and
    ``metadata.yaml``. The same methods as :class:`~vivride_ros.bag.mcap_io.BagWriter`.

    Messages are committed on :meth:`flush` and :meth:`close` (what was committed survives a
    crash). The directory must not exist (rosbag2's rule); its parent must.
    """

    def __init__(self, path: str | os.PathLike[str], **_ignored: object) -> None:
        self.path = Path(path)
        self.path.mkdir()
        self.file = self.path / f"{self.path.name}_0.db3"
        self._conn = sqlite3.connect(self.file)
        self._conn.executescript(_SCHEMA)
        self._conn.execute("INSERT INTO schema VALUES (4, ?)", (os.environ.get("ROS_DISTRO", "jazzy"),))
        self._topics: dict[str, tuple[int, str, str, str]] = {}  # topic -> id, type, qos, hash
        self._counts: dict[str, int] = {}
        self._defined: set[str] = set()
        self._first: int | None = None
        self._last: int | None = None
        self._closed = False

    def add_topic(self, topic: str, type_name: str, qos: str | Sequence[StoredQos] | None = None,
                  ) -> None:
        """Declare ``topic`` of ``type_name`` with its offered QoS (text or profiles)."""
        self._check_open()
        if not topic or not isinstance(topic, str):
            raise ValueError(f"topic must be a non-empty string, got {topic!r}")
        type_name = normalize_type_name(type_name)
        if topic in self._topics:
            if self._topics[topic][1] != type_name:
                raise ValueError(f"topic {topic} already added as {self._topics[topic][1]}, "
                                 f"not {type_name}")
            return
        qos_text = (dump_profiles([_DEFAULT_OFFER]) if qos is None else
                    qos if isinstance(qos, str) else dump_profiles(list(qos)))
        text = schema_text(type_name)  # raises UnknownTypeError when not installed
        digest = type_hash(type_name)
        tid = len(self._topics) + 1
        self._conn.execute("INSERT INTO topics VALUES (?, ?, ?, 'cdr', ?, ?)",
                           (tid, topic, type_name, qos_text, digest))
        if type_name not in self._defined:
            self._conn.execute("INSERT INTO message_definitions (topic_type, encoding, "
                               "encoded_message_definition, type_description_hash) VALUES "
                               "(?, 'ros2msg', ?, ?)", (type_name, text, digest))
            self._defined.add(type_name)
        self._topics[topic] = (tid, type_name, qos_text, digest)
        self._counts[topic] = 0

    @property
    def topics(self) -> dict[str, str]:
        """topic -> type name of every topic added."""
        return {t: v[1] for t, v in self._topics.items()}

    @property
    def counts(self) -> dict[str, int]:
        """topic -> messages written so far."""
        return dict(self._counts)

    def write(self, topic: str, data: bytes, log_time_ns: int,
              publish_time_ns: int | None = None) -> None:
        """Write one serialized message (sqlite3 keeps one time: ``log_time_ns``)."""
        self._check_open()
        entry = self._topics.get(topic)
        check_write(topic, entry is not None, data, log_time_ns)
        assert entry is not None
        self._conn.execute("INSERT INTO messages (topic_id, timestamp, data) VALUES (?, ?, ?)",
                           (entry[0], int(log_time_ns), bytes(data)))
        self._counts[topic] += 1
        self._first = log_time_ns if self._first is None else min(self._first, log_time_ns)
        self._last = log_time_ns if self._last is None else max(self._last, log_time_ns)

    def write_message(self, topic: str, msg: object, log_time_ns: int,
                      publish_time_ns: int | None = None) -> None:
        """Serialize an rclpy message and write it; adds ``topic`` on first use."""
        if topic not in self._topics:
            self.add_topic(topic, type_name_of(msg))
        self.write(topic, serialize(msg), log_time_ns, publish_time_ns)

    def flush(self) -> None:
        """Commit what was written (it survives a crash of this process from then on)."""
        self._check_open()
        self._conn.commit()

    def close(self) -> None:
        """Commit, write the metadata (table and ``metadata.yaml``) and close; idempotent."""
        if self._closed:
            return
        self._closed = True
        try:
            topics = {t: (v[1], v[2], v[3]) for t, v in self._topics.items()}
            meta = rosbag2_metadata("sqlite3", [self.file.name], topics, self._counts,
                                    self._first, self._last)
            self._conn.execute("INSERT INTO metadata (metadata_version, metadata) VALUES (9, ?)",
                               (meta,))
            self._conn.commit()
            (self.path / "metadata.yaml").write_text(meta, encoding="utf-8")
        finally:
            self._conn.close()

    def _check_open(self) -> None:
        if self._closed:
            raise ValueError(f"{self.path}: the writer is closed")

    def __enter__(self) -> Sqlite3Writer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
