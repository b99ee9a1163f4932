"""Where a recording's files are, checked the same way for every storage backend.

A recording is one file or a rosbag2 directory (``metadata.yaml`` plus the storage files it
lists). Whatever the storage (MCAP here; sqlite3 can use the same functions), the files are
found and opened through this module, which refuses:

* anything that is not a regular file (a FIFO given as the bag would hang a reader, a device
  would be read forever): :func:`open_storage_file`;
* a ``metadata.yaml`` that is not a regular file, larger than :data:`MAX_METADATA_BYTES`, or
  YAML beyond the limits of :mod:`vivride_ros.untrusted` (nesting, alias expansion, duplicate
  keys): :func:`read_metadata`;
* files named in ``metadata.yaml`` that do not lie inside the bag's directory (absolute paths,
  ``..``, symbolic links pointing out): :func:`storage_files`.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import yaml

from ..untrusted import FileRefused, load_yaml_text, open_regular, quote, read_regular

__all__ = ["BagPathError", "MAX_METADATA_BYTES", "MAX_STORAGE_FILES", "open_storage_file",
           "read_metadata", "storage_files"]

#: Largest rosbag2 metadata.yaml read, bytes (a large bag's is tens of kB).
MAX_METADATA_BYTES = 4 * 2**20
#: Most storage files one recording may list.
MAX_STORAGE_FILES = 10_000


class BagPathError(Exception):
    """A recording's file or directory that cannot or must not be read (the message says why)."""


def open_storage_file(path: Path) -> tuple[int, int]:
    """Open one storage file read-only: (descriptor, size). Refuses non-regular files."""
    try:
        fd = open_regular(path)
    except FileNotFoundError:
        raise BagPathError(f"{path}: no such file") from None
    except FileRefused as exc:
        raise BagPathError(str(exc)) from None
    except OSError as exc:
        raise BagPathError(f"{path}: cannot open ({exc.strerror or exc})") from None
    return fd, os.fstat(fd).st_size


def read_metadata(directory: Path) -> dict[str, Any] | None:
    """The ``rosbag2_bagfile_information`` mapping of ``directory/metadata.yaml``; None when the
    directory has none. Raises :class:`BagPathError` for one that cannot be used."""
    meta = directory / "metadata.yaml"
    if not os.path.lexists(meta):
        return None
    try:
        data = load_yaml_text(read_regular(meta, MAX_METADATA_BYTES), max_bytes=MAX_METADATA_BYTES)
    except FileRefused as exc:
        raise BagPathError(f"{exc}") from None
    except OSError as exc:
        raise BagPathError(f"{meta}: cannot read ({exc.strerror or exc})") from None
    except yaml.YAMLError as exc:
        text = " ".join(str(exc).split())[:200]
        raise BagPathError(f"{meta}: not usable YAML ({text})") from None
    if data is None:
        return None
    info = data.get("rosbag2_bagfile_information") if isinstance(data, dict) else None
    if not isinstance(info, dict):
        raise BagPathError(f"{meta}: no rosbag2_bagfile_information mapping")
    return info


def _inside(directory: Path, name: Any) -> Path:
    if not isinstance(name, str) or not name or "\x00" in name:
        raise BagPathError(f"{directory / 'metadata.yaml'}: relative_file_paths entry "
                           f"{quote(name)} is not a file name")
    rel = Path(name)
    candidate = directory / rel
    root = directory.resolve()
    try:
        resolved = candidate.resolve()
    except (OSError, RuntimeError) as exc:  # a symlink loop
        raise BagPathError(f"{candidate}: cannot resolve ({exc})") from None
    if rel.is_absolute() or not resolved.is_relative_to(root):
        raise BagPathError(f"{directory / 'metadata.yaml'}: {quote(name)} lies outside the "
                           f"bag directory {directory}; refused")
    return candidate


def _split_index(path: Path) -> tuple[int, str]:
    stem = path.stem
    tail = stem.rsplit("_", 1)[-1]
    return (int(tail), stem) if tail.isdigit() else (-1, stem)


def storage_files(path: str | os.PathLike[str], suffix: str | tuple[str, ...]) -> list[Path]:
    """The storage files (``suffix``, e.g. ".mcap", or a tuple of endings: ``(".db3",)`` for
    sqlite3) of a recording: ``[path]`` for a file; for a rosbag2 directory, those its
    ``metadata.yaml`` lists (``relative_file_paths``, each inside the directory), else its
    ``*<suffix>`` files in split order."""
    suffixes = (suffix,) if isinstance(suffix, str) else tuple(suffix)
    path = Path(path)
    if not path.is_dir():
        return [path]
    listed: list[Path] = []
    info = read_metadata(path)
    if info is not None:
        rel = info.get("relative_file_paths") or []
        if not isinstance(rel, list) or len(rel) > MAX_STORAGE_FILES:
            raise BagPathError(f"{path / 'metadata.yaml'}: relative_file_paths must be a list "
                               f"of at most {MAX_STORAGE_FILES} names")
        listed = [_inside(path, p) for p in rel if isinstance(p, str) and p.endswith(suffixes)]
        listed += [_inside(path, p) for p in rel if not isinstance(p, str)]
    if not listed:
        listed = sorted((p for p in path.iterdir() if p.name.endswith(suffixes)),
                        key=_split_index)[:MAX_STORAGE_FILES]
    if not listed:
        raise BagPathError(f"{path}: a directory without any {' or '.join(suffixes)} file")
    return listed
