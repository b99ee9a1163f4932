"""The live vivride node: deck accelerations in, VIV state, comfort and advisories out.

Thin ROS shell over :class:`vivride_ros.pipeline.Pipeline` (the same chain ``vivride replay``
runs offline). Topics (relative names follow the node's namespace, so ``-r __ns:=/bridge_a`` moves
them; /diagnostics stays global and its statuses carry the bridge name):

* in:  ``vivride/acceleration`` (vivride_msgs/AccelerationBlock), ``vivride/imu``
  (sensor_msgs/Imu) — sensor-data QoS (best effort, keep last 50).
* out: ``vivride/viv_state`` (VivState), ``vivride/comfort`` (ComfortEstimate) — reliable, keep
  last 10; ``vivride/advisory`` (Advisory) — reliable, transient local, depth 1: a late subscriber
  gets the advisory in force at once; published on every change and every ``advisory_period_s``;
  ``/diagnostics`` (diagnostic_msgs/DiagnosticArray) once per update.

Updates are driven by the data: whenever the newest sample time crosses the next multiple of
``safety_period_s`` the pipeline ticks (a full update every ``update_period_s``, a safety step
for the components near a limit in between), exactly as ``vivride replay`` does, so live and
offline runs step at the same data times. VivState follows every full update and every safety
step that re-estimated something; ComfortEstimate and /diagnostics follow full updates. A timer on the node's clock (ROS time, honouring use_sim_time)
steps anyway when no data arrived for two periods, so staleness is reported and the node never
goes quiet.

Bad data never stops the node: it is counted and reported on /diagnostics. Bad parameters stop
it at start with a message naming the parameter.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
import time
from typing import Any

from .env import ensure_ros_environment

ensure_ros_environment()

import rclpy  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.qos import (  # noqa: E402
    QoSDurabilityPolicy,
    QoSHistoryPolicy,
    QoSProfile,
    QoSReliabilityPolicy,
)
from sensor_msgs.msg import Imu  # noqa: E402
from vivride_msgs.msg import AccelerationBlock, Advisory, ComfortEstimate, VivState  # noqa: E402

from ..advisory import AdvisoryHold, Decision  # noqa: E402
from ..config import ConfigError  # noqa: E402
from ..pipeline import StepSchedule  # noqa: E402
from ..runtime import build_pipeline  # noqa: E402
from ..settings import ESTIMATOR_PREFIX, PARAMETERS, Settings, all_defaults, settings_from_values  # noqa: E402
from . import convert  # noqa: E402

SENSOR_QOS = QoSProfile(history=QoSHistoryPolicy.KEEP_LAST, depth=50,
                        reliability=QoSReliabilityPolicy.BEST_EFFORT,
                        durability=QoSDurabilityPolicy.VOLATILE)
OUTPUT_QOS = QoSProfile(history=QoSHistoryPolicy.KEEP_LAST, depth=10,
                        reliability=QoSReliabilityPolicy.RELIABLE,
                        durability=QoSDurabilityPolicy.VOLATILE)
ADVISORY_QOS = QoSProfile(history=QoSHistoryPolicy.KEEP_LAST, depth=1,
                          reliability=QoSReliabilityPolicy.RELIABLE,
                          durability=QoSDurabilityPolicy.TRANSIENT_LOCAL)

TOPIC_VIV_STATE = "vivride/viv_state"
TOPIC_COMFORT = "vivride/comfort"
TOPIC_ADVISORY = "vivride/advisory"
TOPIC_DIAGNOSTICS = "/diagnostics"


class ParameterFault(Exception):
    """A parameter or configuration file is invalid; the node must not start."""


def _descriptor(name: str, default: Any) -> ParameterDescriptor:
    desc = ParameterDescriptor()
    p = next((q for q in PARAMETERS if q.name == name), None)
    if p is not None:
        desc.description = p.description
        if p.choices:
            desc.additional_constraints = "one of: " + ", ".join(repr(c) for c in p.choices)
        if p.min_value is not None and isinstance(default, float):
            desc.floating_point_range = [FloatingPointRange(from_value=float(p.min_value),
                                                            to_value=float(p.max_value), step=0.0)]
    else:
        desc.description = f"VIV estimator parameter (TrackerParams.{name[len(ESTIMATOR_PREFIX):]})"
    desc.read_only = True
    return desc


class VivrideNode(Node):
    """One node per bridge: ingest -> pipeline -> publishers, with diagnostics and persistence."""

    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__("vivride", **node_kwargs)
        values: dict[str, Any] = {}
        for name, default in all_defaults().items():
            try:
                self.declare_parameter(name, default, _descriptor(name, default))
            except Exception as exc:  # rclpy raises several types for a bad override
                raise ParameterFault(f"parameter {name}: {exc}") from None
            values[name] = self.get_parameter(name).value
        try:
            self.settings: Settings = settings_from_values(values, where="parameter ")
            self.runtime = build_pipeline(self.settings)
        except (ConfigError, ValueError) as exc:
            raise ParameterFault(str(exc)) from None
        self.pipeline = self.runtime.pipeline
        self.bridge_name = self.runtime.bridge_name
        self._state_file = self.settings.path("state_file")
        self._restored = False
        self._restore_state()

        self.pub_state = self.create_publisher(VivState, TOPIC_VIV_STATE, OUTPUT_QOS)
        self.pub_comfort = self.create_publisher(ComfortEstimate, TOPIC_COMFORT, OUTPUT_QOS)
        self.pub_advisory = self.create_publisher(Advisory, TOPIC_ADVISORY, ADVISORY_QOS)
        self.pub_diag = self.create_publisher(DiagnosticArray, TOPIC_DIAGNOSTICS, OUTPUT_QOS)
        self.create_subscription(AccelerationBlock, self.settings["block_topic"], self._on_block, SENSOR_QOS)
        self.create_subscription(Imu, self.settings["imu_topic"], self._on_imu, SENSOR_QOS)
        self._ingest_errors = 0
        self._last_output = None
        self._schedule = StepSchedule(self.settings["safety_period_s"], max_catch_up=100)
        self._last_step_wall = time.monotonic()
        self._advisory_stamp_s: float | None = None
        self._timer = self.create_timer(self.settings["update_period_s"], self._on_timer)
        self._adv_timer = self.create_timer(self.settings["advisory_period_s"], self._publish_advisory)
        if self.pipeline.hold.current is not None:
            self._publish_advisory()
        self.get_logger().info(
            f"vivride node for bridge '{self.bridge_name}': {len(self.runtime.sensors)} sensors, "
            f"comfort method {self.settings['comfort_method']}, inputs {self.resolve_topic_name(self.settings['block_topic'])} "
            f"and {self.resolve_topic_name(self.settings['imu_topic'])}")

    # -- persistence ----------------------------------------------------------------------------
    def _restore_state(self) -> None:
        if self._state_file is None or not self._state_file.exists():
            return
        try:
            data = json.loads(self._state_file.read_text(encoding="utf-8"))
            hold = AdvisoryHold.from_json(data, hold_s=self.settings["hold_s"])
        except (OSError, ValueError) as exc:
            self.get_logger().error(f"state_file {self._state_file}: cannot restore ({exc}); starting without it")
            return
        if hold.current is not None:
            self.pipeline.hold = hold
            self._restored = True
            self.get_logger().warning(
                f"restored advisory {hold.current.level.name} from {self._state_file}; it holds until "
                "confirmed or changed by a fresh estimate")

    def _persist_state(self) -> None:
        if self._state_file is None:
            return
        try:
            self._state_file.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=self._state_file.parent, prefix=".vivride-state-")
            with os.fdopen(fd, "w", encoding="utf-8") as fh:
                json.dump(self.pipeline.hold.to_json(), fh)
            os.replace(tmp, self._state_file)
        except OSError as exc:
            self.get_logger().error(f"state_file {self._state_file}: cannot write ({exc})")

    # -- ingest ---------------------------------------------------------------------------------
    def _on_block(self, msg: AccelerationBlock) -> None:
        try:
            t0 = convert.time_s(msg.header.stamp)
            fs = float(msg.sample_rate_hz)
            self.pipeline.add_block(msg.header.frame_id, t0, fs, msg.samples, list(msg.axis_names),
                                    int(msg.sequence))
        except (ValueError, TypeError) as exc:
            self._ingest_errors += 1
            self.get_logger().warning(f"block from {msg.header.frame_id!r} rejected: {exc}",
                                      throttle_duration_sec=10.0)
            return
        n_axes = max(len(msg.axis_names), 1)
        n = len(msg.samples) // n_axes
        if fs > 0 and n > 0 and math.isfinite(t0):
            self._data_time(t0 + (n - 1) / fs)

    def _on_imu(self, msg: Imu) -> None:
        t = convert.time_s(msg.header.stamp)
        self.pipeline.add_imu(msg.header.frame_id, t, float(msg.linear_acceleration.z))
        self._data_time(t)

    # -- output ---------------------------------------------------------------------------------
    def _now_s(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _data_time(self, t_s: float) -> None:
        """Step whenever the data time crosses the next update time — as `vivride replay` does.

        So live and offline runs step at the same data times and give the same answers, and the
        advisory follows the block that crosses an update boundary within milliseconds.
        """
        for t_step in self._schedule.advance(t_s):
            self._step(t_step)

    def _on_timer(self) -> None:
        """No data-driven step for two periods: step on the node's clock to report staleness."""
        now_wall = time.monotonic()
        if now_wall - self._last_step_wall >= 2.0 * self.settings["update_period_s"]:
            self._step(self._now_s(), from_timer=True)

    def _step(self, t_s: float, from_timer: bool = False) -> None:
        self._last_step_wall = time.monotonic()
        out = self.pipeline.step(t_s) if from_timer else self.pipeline.tick(t_s)
        if out is None:  # a safety step with nothing near a limit: nothing to publish
            return
        self._last_output = out
        self.pub_state.publish(convert.viv_state_msg(out, self.bridge_name))
        if out.decision is not None and out.full_update:
            self.pub_comfort.publish(convert.comfort_msg(out, self.bridge_name,
                                                         self.settings["comfort_method"],
                                                         self.settings["road_class"] or None))
            self._restored = False
        if out.advisory_changed:
            self._advisory_stamp_s = t_s
            self._publish_advisory()
            self._persist_state()
            adv = out.advisory
            assert adv is not None
            self.get_logger().info(f"advisory {adv.level.name}: {adv.reason}")
        if not out.full_update:
            return
        extra = [("node", "ERROR" if self._ingest_errors else "OK",
                  f"{self._ingest_errors} input message(s) rejected" if self._ingest_errors else
                  ("no input data: stepping on the clock" if from_timer else "running"),
                  {"ingest_errors": self._ingest_errors, "restored_state": self._restored,
                   "clock_steps": int(from_timer)})]
        self.pub_diag.publish(convert.diagnostics_msg(out, self.bridge_name, t_s, self.get_name(), extra))

    def _publish_advisory(self) -> None:
        hold = self.pipeline.hold
        adv: Decision | None = hold.current
        if adv is None:
            return
        out = self._last_output
        stale = self._restored or out is None or out.decision is None
        stamp = self._advisory_stamp_s if self._advisory_stamp_s is not None else self._now_s()
        self.pub_advisory.publish(convert.advisory_msg(adv, self.bridge_name, stamp,
                                                       hold.since_s if math.isfinite(hold.since_s) else 0.0,
                                                       stale))

    def shutdown(self) -> None:
        """Persist the advisory in force (called on SIGINT/SIGTERM)."""
        self._persist_state()


def list_parameters() -> str:
    """Human-readable table of every parameter with default and description."""
    lines = []
    for name, default in all_defaults().items():
        d = _descriptor(name, default)
        rng = ""
        if d.floating_point_range:
            r = d.floating_point_range[0]
            rng = f" [{r.from_value:g}..{r.to_value:g}]"
        if d.additional_constraints:
            rng += f" ({d.additional_constraints})"
        lines.append(f"{name} = {default!r}{rng}\n    {d.description}")
    return "\n".join(lines)


def run_node(ros_args: list[str]) -> int:
    """Start the node with ``ros_args`` (everything after --ros-args) and spin until shutdown."""
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    rclpy.init(args=["vivride", *ros_args])
    try:
        node = VivrideNode()
    except ParameterFault as exc:
        print(f"vivride node: refusing to start: {exc}", flush=True)
        rclpy.try_shutdown()
        return 2
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    # SIGINT and SIGTERM: rclpy's own (C-level) handlers shut the context down and wake the
    # executor even while it waits with no timer due (sim time without /clock); a Python-level
    # handler would only run after the wait returns.
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0

