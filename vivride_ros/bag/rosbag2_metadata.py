"""rosbag2's bag metadata (``metadata.yaml``, version 8/9), shared by the MCAP and sqlite3 writers."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence

import yaml


def metadata_dict(storage: str, files: Sequence[str], topics: Mapping[str, tuple[str, str, str]],
                  counts: Mapping[str, int], first_ns: int | None, last_ns: int | None) -> dict:
    """The ``rosbag2_bagfile_information`` mapping: ``topics`` maps name -> (type, offered QoS
    text, type description hash); ``counts`` name -> messages; times in ns (None: empty bag)."""
    start = first_ns if first_ns is not None else 0
    duration = (last_ns - first_ns) if first_ns is not None and last_ns is not None else 0
    total = sum(counts.values())
    return {
        "version": 8 if storage == "mcap" else 9,
        "storage_identifier": storage,
        "duration": {"nanoseconds": duration},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": total,
        "topics_with_message_count": [
            {
                "topic_metadata": {
                    "name": name,
                    "type": type_name,
                    "serialization_format": "cdr",
                    "offered_qos_profiles": qos,
                    "type_description_hash": digest,
                },
                "message_count": counts.get(name, 0),
            }
            for name, (type_name, qos, digest) in sorted(topics.items())
        ],
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": list(files),
        "files": [{
            "path": f,
            "starting_time": {"nanoseconds_since_epoch": start},
            "duration": {"nanoseconds": duration},
            "message_count": total,
        } for f in files],
        "custom_data": None,
        "ros_distro": os.environ.get("ROS_DISTRO", "jazzy"),
    }


def dump(data: dict) -> str:
    """YAML text as rosbag2 writes it (block style, keys in order)."""
    return yaml.safe_dump(data, sort_keys=False, default_flow_style=False, width=10**9)


def rosbag2_metadata(storage: str, files: Sequence[str], topics: Mapping[str, tuple[str, str, str]],
                     counts: Mapping[str, int], first_ns: int | None, last_ns: int | None) -> str:
    """The text of a ``metadata.yaml`` (under its ``rosbag2_bagfile_information`` key)."""
    return dump({"rosbag2_bagfile_information": metadata_dict(storage, files, topics, counts,
                                                              first_ns, last_ns)})
