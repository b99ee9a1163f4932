"""Serialized messages carry zero padding (vivride_ros.bag.cdr_pad), checked against the
independent ``rosbags`` CDR codec: which bytes are padding is found by asking rosbags which bytes
its decoder ignores, and the canonical bytes are rosbags' own serialization.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from vivride_ros.bag.cdr_pad import zero_padding
from vivride_ros.bag.mcap_io import serialize, type_name_of

MSG_DIR = Path(__file__).resolve().parents[2] / "msg_defs" / "vivride_msgs" / "msg"
TYPES = ["sensor_msgs/msg/Imu", "geometry_msgs/msg/AccelStamped",
         "diagnostic_msgs/msg/DiagnosticArray", "std_msgs/msg/String"] + sorted(
    f"vivride_msgs/msg/{p.stem}" for p in MSG_DIR.glob("*.msg"))


@pytest.fixture(scope="module")
def typestore():
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for p in MSG_DIR.glob("*.msg"):
        types.update(get_types_from_msg(p.read_text(), f"vivride_msgs/msg/{p.stem}"))
    ts.register(types)
    return ts


def _fill(msg, k: int):  # noqa: ANN001, ANN202
    """Every field of an rclpy message set, strings and sequences of lengths that vary with
    ``k`` (so that padding falls at many places)."""
    import importlib

    for name, ftype in msg.get_fields_and_field_types().items():
        value = getattr(msg, name)
        seq = ftype.startswith("sequence<")
        inner = ftype[9:-1].split(",")[0] if seq else ftype.split("[")[0]
        n = (k + len(name)) % 4
        if "/" in inner:
            pkg, typ = inner.split("/")
            cls = getattr(importlib.import_module(f"{pkg}.msg"), typ)
            make = lambda i, cls=cls: _fill(cls(), k + i)  # noqa: E731
        elif inner.startswith("string"):
            make = lambda i: "abcdefghi"[:(k + i + len(name)) % 9]  # noqa: E731
        elif inner == "boolean":
            make = lambda i: (k + i) % 2 == 1  # noqa: E731
        elif inner in ("double", "float"):
            make = lambda i: 1.5 + k + i  # noqa: E731
        elif inner == "octet":
            make = lambda i: bytes([(k + i) % 3])  # noqa: E731
        elif inner in ("uint8", "int8", "char"):
            make = lambda i: (k + i) % 7 + 1  # noqa: E731
        elif "int" in inner:
            make = lambda i: (k + i) % 1000 + 1  # noqa: E731
        else:
            raise AssertionError(f"{name}: {ftype}")
        if seq:
            setattr(msg, name, [make(i) for i in range(n)])
        elif "[" in ftype:
            setattr(msg, name, [make(i) for i in range(len(value))])
        else:
            setattr(msg, name, make(0))
    return msg


def _padding_positions(ts, data: bytes, type_name: str) -> list[int]:  # noqa: ANN001
    """The bytes after the header that rosbags' decoder ignores: changing one to 0x00 or to
    0xAA gives back the same message (rosbags re-serializes it to ``data``)."""
    out = []
    for i in range(4, len(data)):
        same = True
        for v in (0x00, 0xAA):
            b = bytearray(data)
            b[i] = v
            try:
                same &= bytes(ts.serialize_cdr(ts.deserialize_cdr(bytes(b), type_name),
                                               type_name)) == data
            except Exception:  # noqa: BLE001 - a length byte changed: not padding
                same = False
        if same:
            out.append(i)
    return out


@pytest.mark.parametrize("type_name", TYPES)
def test_serialized_messages_have_zero_padding_and_garbage_is_cleared(typestore, type_name):
    import importlib

    pkg, _, typ = type_name.split("/")
    cls = getattr(importlib.import_module(f"{pkg}.msg"), typ)
    checked = 0
    for k in range(4):
        msg = _fill(cls(), k)
        ours = serialize(msg)
        # rosbags decodes ours and writes it again byte for byte (its buffer is zeroed)
        canonical = bytes(typestore.serialize_cdr(typestore.deserialize_cdr(ours, type_name),
                                                  type_name))
        assert ours == canonical
        pads = _padding_positions(typestore, ours, type_name)
        garbage = bytearray(ours)
        for i in pads:
            garbage[i] = 0xA5
        assert zero_padding(bytes(garbage), type_name) == canonical
        checked += len(pads)
    if type_name not in ("std_msgs/msg/String",):
        assert checked > 0  # (the cases do put padding somewhere)


def test_what_does_not_fit_its_definition_is_returned_unchanged():
    from sensor_msgs.msg import Imu

    data = serialize(Imu())
    for bad in (data[:-3], data[:20], b"", b"\x00\x01", data + bytes(12), b"\x01" + data[1:]):
        assert zero_padding(bad, "sensor_msgs/msg/Imu") == bad
    assert zero_padding(data, "no_such_pkg/msg/Thing") == data
    assert type_name_of(Imu()) == "sensor_msgs/msg/Imu"


def test_a_scenario_written_twice_in_two_processes_is_the_same_bytes(tmp_path):
    """`vivride synth` of one seed gives one file, whatever the memory of the process."""
    import subprocess
    import sys

    code = ("import sys; from pathlib import Path; "
            "from vivride_ros.ros.env import ensure_ros_environment; ensure_ros_environment(); "
            "from vivride_ros.scenarios.synth import synthesize; "
            "from vivride_ros.scenarios.writer import write_scenario; "
            "x = [bytearray(b'\\xa5' * 4096) for _ in range(int(sys.argv[2]))]; del x; "
            "res = synthesize(name='p', duration_s=3.0, sensor_ids=['a', 'bb', 'ccc'], "
            "x_m=[100.0, 500.0, 900.0], fs_hz=50.0, message_type=sys.argv[3], seed=4); "
            "write_scenario(res, Path(sys.argv[1]), block_s=0.1)")
    for kind in ("vivride_msgs/msg/AccelerationBlock", "sensor_msgs/msg/Imu"):
        files = []
        for i, junk in enumerate((0, 500)):
            d = tmp_path / f"{kind.split('/')[-1]}{i}"
            d.mkdir()
            f = d / "p.mcap"  # (one name: the file name is stored in the file)
            subprocess.run([sys.executable, "-c", code, str(f), str(junk), kind], check=True)
            files.append(f.read_bytes())
        assert files[0] == files[1]
