"""The storage layer's one interface: read and write rosbag2 recordings in MCAP or sqlite3.

Modelled on the storage plugins of the rosbags library: each backend module
(:mod:`~vivride_ros.bag.mcap_io`, :mod:`~vivride_ros.bag.sqlite_io`) offers the same
``list_channels(path, report)`` and ``read_messages(path, topics, report)`` and a writer class
with the same methods; this module picks the backend from the recording itself:

* a file: by its magic bytes (``SQLite format 3`` or the MCAP magic); anything else is handed to
  the MCAP backend, which says why it is not a recording;
* a rosbag2 directory: by the files its ``metadata.yaml`` lists (or, without one, the files it
  holds): ``.db3`` splits are sqlite3, ``.mcap`` splits MCAP.

Everything that reads a bag (replay, play, the archive tools) goes through :func:`list_channels`
and :func:`read_messages` here; messages come as :class:`BagMessage` (raw CDR) from either.
"""

from __future__ import annotations

import os
from collections.abc import Collection, Iterator
from pathlib import Path
from types import ModuleType
from typing import Any

from . import mcap_io, sqlite_io
from .mcap_io import (BagMessage, BagReadError, BagWriter, ChannelInfo, MessageBatch, ReadReport,
                      bag_files)
from .sqlite_io import Sqlite3Writer

__all__ = ["BagMessage", "BagReadError", "ChannelInfo", "ReadReport", "STORAGES", "storage_of",
           "list_channels", "read_messages", "read_batches", "MessageBatch", "open_writer"]

#: Storage identifier (as in rosbag2's metadata.yaml) -> backend module.
STORAGES: dict[str, ModuleType] = {"mcap": mcap_io, "sqlite3": sqlite_io}
_WRITERS: dict[str, type] = {"mcap": BagWriter, "sqlite3": Sqlite3Writer}


def storage_of(path: str | os.PathLike[str]) -> str:
    """``"mcap"`` or ``"sqlite3"``: the storage of the recording at ``path``.

    Raises :class:`BagReadError` for a directory that holds neither.
    """
    p = Path(path)
    if p.is_dir():
        files = bag_files(p, (".mcap",) + sqlite_io.SUFFIXES)
        return "sqlite3" if all(f.suffix in sqlite_io.SUFFIXES for f in files) else "mcap"
    return "sqlite3" if sqlite_io.is_sqlite(p) else "mcap"


def list_channels(path: str | os.PathLike[str], report: ReadReport | None = None,
                  ) -> list[ChannelInfo]:
    """The channels (topics) of a recording in either storage."""
    return STORAGES[storage_of(path)].list_channels(path, report)


def read_messages(path: str | os.PathLike[str], topics: Collection[str] | None = None,
                  report: ReadReport | None = None) -> Iterator[BagMessage]:
    """The messages of a recording in either storage, in log-time order (see the backends)."""
    return STORAGES[storage_of(path)].read_messages(path, topics, report)


def read_batches(path: str | os.PathLike[str], topics: Collection[str] | None = None,
                 report: ReadReport | None = None, file_order: bool = False,
                 side: mcap_io.SideMessages | None = None) -> Iterator[BagMessage | MessageBatch]:
    """:func:`read_messages` with runs of uniform messages as :class:`MessageBatch` arrays
    (MCAP chunks, :func:`~vivride_ros.bag.mcap_io.read_batches`); sqlite3 gives messages.
    ``file_order`` (MCAP): in the order written, not by log time (an input log, whose log
    times go back where the node's clock did: :attr:`ChannelInfo.arrival_order`). ``side``
    (MCAP): the messages of its topics set aside into it, not yielded
    (:class:`~vivride_ros.bag.mcap_io.SideMessages`; sqlite3 yields them)."""
    storage = storage_of(path)
    if storage == "mcap":
        return mcap_io.read_batches(path, topics, report, file_order, side)
    return STORAGES[storage].read_messages(path, topics, report)


def open_writer(path: str | os.PathLike[str], storage: str = "mcap", **options: Any) -> Any:
    """A writer for a new recording: :class:`~vivride_ros.bag.mcap_io.BagWriter` (an ``.mcap``
    file) or :class:`~vivride_ros.bag.sqlite_io.Sqlite3Writer` (a rosbag2 directory).

    Both have ``add_topic``, ``write``, ``write_message``, ``flush``, ``close``, ``topics`` and
    ``counts``; ``options`` (``compression``, ``chunk_size``) apply to MCAP.
    """
    if storage not in _WRITERS:
        raise ValueError(f"storage {storage!r}: expected one of {', '.join(_WRITERS)}")
    return _WRITERS[storage](path, **options)
