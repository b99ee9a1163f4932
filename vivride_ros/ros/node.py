"""The live vivride node: deck accelerations in, VIV state, comfort and advisories out.

Thin ROS shell over :class:`vivride_ros.pipeline.Pipeline` (the same chain ``vivride replay``
runs offline). Topics (relative names follow the node's namespace, so ``-r __ns:=/bridge_a`` moves
them; /diagnostics stays global and its statuses carry the bridge name):

* in:  ``vivride/acceleration`` (vivride_msgs/AccelerationBlock), ``vivride/imu``
  (sensor_msgs/Imu) — sensor-data QoS (best effort, keep last 16 per configured sensor, at
  least 50), subscribed raw and decoded by the decoders ``vivride replay`` uses.
* out: ``vivride/viv_state`` (VivState), ``vivride/comfort`` (ComfortEstimate) — reliable, keep
  last 10; ``vivride/advisory`` (Advisory) — reliable, transient local, depth 1: a late subscriber
  gets the advisory in force at once; published on every change and every ``advisory_period_s``;
  ``/diagnostics`` (diagnostic_msgs/DiagnosticArray) once per update.

Updates are driven by the data: whenever the newest sample time crosses the next multiple of
``update_period_s`` the pipeline steps, exactly as ``vivride replay`` does, so live and offline
runs step at the same data times. A timer on the node's clock (ROS time, honouring use_sim_time)
steps anyway when no data arrived for two periods, so staleness is reported and the node never
goes quiet.

Only stamps within the tolerance window around the node clock (``stamp_future_tolerance_s``,
``stamp_past_tolerance_s``) drive the schedule; others are refused, counted and named.

Bad data never stops the node: it is counted and reported on /diagnostics. Bad parameters stop
it at start with a message naming the parameter (exit status 2). A damaged state file is moved
aside and salvaged (:mod:`vivride_ros.state_file`).
"""

from __future__ import annotations

import math
import re
import time
from typing import Any

from .env import ensure_ros_environment

ensure_ros_environment()

import rclpy  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor  # noqa: E402
from rclpy._rclpy_pybind11 import RCLError  # noqa: E402
from rclpy.exceptions import ParameterUninitializedException  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.qos import (  # noqa: E402
    QoSDurabilityPolicy,
    QoSHistoryPolicy,
    QoSProfile,
    QoSReliabilityPolicy,
)
from sensor_msgs.msg import Imu  # noqa: E402
from vivride_msgs.msg import AccelerationBlock, Advisory, ComfortEstimate, VivState  # noqa: E402

from ..advisory import Decision  # noqa: E402
from ..config import ConfigError, load_yaml  # noqa: E402
from ..runtime import build_pipeline  # noqa: E402
from ..settings import ESTIMATOR_PREFIX, PARAMETERS, Settings, all_defaults, settings_from_values  # noqa: E402
from ..state_file import load_state, save_state  # noqa: E402
from ..untrusted import quote  # noqa: E402
from . import convert  # noqa: E402

#: Sensor input queue: keep-last SENSOR_QUEUE_PER_SENSOR messages per configured sensor (at
#: least SENSOR_QUEUE_MIN), so the blocks of every sensor arriving together while the node is
#: busy with an update are all kept (64 sensors -> depth 1024).
SENSOR_QUEUE_PER_SENSOR = 16
SENSOR_QUEUE_MIN = 50


def sensor_qos(n_sensors: int) -> QoSProfile:
    """Best-effort, volatile sensor-data QoS with a queue sized for ``n_sensors``."""
    return QoSProfile(history=QoSHistoryPolicy.KEEP_LAST,
                      depth=max(SENSOR_QUEUE_MIN, SENSOR_QUEUE_PER_SENSOR * n_sensors),
                      reliability=QoSReliabilityPolicy.BEST_EFFORT,
                      durability=QoSDurabilityPolicy.VOLATILE)


SENSOR_QOS = sensor_qos(1)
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
                values[name] = self.get_parameter(name).value
            except ParameterUninitializedException:
                # rcl gives an override such as `-p vehicles:=[]` no type at all
                raise ParameterFault(f"parameter {name}: the value given has no type (an empty "
                                     "list?); give at least one entry") from None
            except Exception as exc:  # rclpy raises several types for a bad override
                raise ParameterFault(f"parameter {name}: {quote(str(exc), 200)}") from None
        try:
            self.settings: Settings = settings_from_values(values, where="parameter ")
            self.runtime = build_pipeline(self.settings)
        except (ConfigError, ValueError) as exc:
            raise ParameterFault(str(exc)) from None
        self.pipeline = self.runtime.pipeline
        self.bridge_name = self.runtime.bridge_name
        self._state_file = self.settings.path("state_file")
        self._restored = False
        self._state_problem = ""
        self._restore_state()

        self.pub_state = self.create_publisher(VivState, TOPIC_VIV_STATE, OUTPUT_QOS)
        self.pub_comfort = self.create_publisher(ComfortEstimate, TOPIC_COMFORT, OUTPUT_QOS)
        self.pub_advisory = self.create_publisher(Advisory, TOPIC_ADVISORY, ADVISORY_QOS)
        self.pub_diag = self.create_publisher(DiagnosticArray, TOPIC_DIAGNOSTICS, OUTPUT_QOS)
        # Raw subscriptions: the node decodes the CDR bytes itself with the decoders replay uses,
        # so a malformed message is one counted message, live as offline (rmw would drop it
        # unseen).
        qos = sensor_qos(len(self.runtime.sensors))
        self.sensor_queue_depth = qos.depth
        self.create_subscription(AccelerationBlock, self.settings["block_topic"], self._on_block,
                                 qos, raw=True)
        self.create_subscription(Imu, self.settings["imu_topic"], self._on_imu, qos, raw=True)
        self._last_output = None
        self._schedule = self.pipeline.new_schedule()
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
        if self._state_file is None:
            return
        cfg = self.settings.advisory_config()
        loaded = load_state(self._state_file, self.settings["hold_s"], cfg.speed_min_kmh,
                            cfg.speed_max_kmh)
        if loaded is None:
            return
        if not loaded.valid:
            self._state_problem = loaded.problem
            where = f"moved to {loaded.moved_to}" if loaded.moved_to else "left in place"
            held = (f"starting with {loaded.hold.current.level.name} (the most restrictive level "
                    "its readable part supports), stale until fresh data"
                    if loaded.hold is not None and loaded.hold.current is not None
                    else "nothing readable in it: no advisory until fresh data")
            self.get_logger().error(f"state_file {self._state_file}: invalid ({loaded.problem}); "
                                    f"{where}; {held}")
        hold = loaded.hold
        if hold is not None and hold.current is not None:
            self.pipeline.hold = hold
            self._restored = True
            if loaded.valid:
                self.get_logger().warning(
                    f"restored advisory {hold.current.level.name} from {self._state_file}; it "
                    "holds until confirmed or changed by a fresh estimate")

    def _persist_state(self) -> None:
        if self._state_file is None:
            return
        try:
            save_state(self._state_file, self.pipeline.hold)
        except OSError as exc:
            self.get_logger().error(f"state_file {self._state_file}: cannot write "
                                    f"({exc.strerror or exc})", throttle_duration_sec=60.0)

    # -- ingest ---------------------------------------------------------------------------------
    def _received_s(self) -> float | None:
        """The node clock as the receive time of input (None while sim time has not started:
        stamps cannot be judged then)."""
        ns = self.get_clock().now().nanoseconds
        return ns * 1e-9 if ns > 0 else None

    def _on_block(self, data: bytes) -> None:
        t_last = self.pipeline.add_serialized_block(data, received_s=self._received_s())
        if t_last is not None:
            self._data_time(t_last)

    def _on_imu(self, data: bytes) -> None:
        t = self.pipeline.add_serialized_imu(data, received_s=self._received_s())
        if t is not None:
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
        out = self.pipeline.step(t_s)
        self._last_output = out
        self.pub_state.publish(convert.viv_state_msg(out, self.bridge_name))
        if out.decision is not None:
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
        extra = [self._node_status(from_timer)]
        self.pub_diag.publish(convert.diagnostics_msg(out, self.bridge_name, t_s, self.get_name(), extra))

    def _node_status(self, from_timer: bool) -> tuple[str, str, str, dict[str, Any]]:
        """/diagnostics status of the node itself: input refused, schedule gaps, state file."""
        c = self.pipeline.counters
        sched = self._schedule
        refused = c["decode_errors"] + c["stamp_rejected"]
        parts, level = [], "OK"
        if refused:
            level = "WARN"
            parts.append(f"{c['decode_errors']} message(s) not decodable, "
                         f"{c['stamp_rejected']} stamped outside the plausible window around "
                         "the node clock (ignored by the step schedule)")
        if self._state_problem:
            level = "WARN"
            parts.append(f"state file was invalid: {self._state_problem[:200]}")
        parts.append("no input data: stepping on the clock" if from_timer else "running")
        return ("node", level, "; ".join(parts),
                {"decode_errors": c["decode_errors"], "stamp_rejected": c["stamp_rejected"],
                 "stamp_rejected_ids": ",".join(self.pipeline._stamp_ids),
                 "schedule_gaps": sched.gap_count, "schedule_skipped_steps": sched.skipped_steps,
                 "sensor_queue_depth": self.sensor_queue_depth,
                 "restored_state": self._restored, "state_file_problem": self._state_problem[:200],
                 "clock_steps": int(from_timer)})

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


def _rcl_message(exc: Exception) -> str:
    """rcl's error text without its C source locations, cut to a readable length."""
    text = " ".join(str(exc).split())
    text = re.sub(r",? at /\S+:\d+", "", text)
    return text if len(text) <= 400 else text[:400] + "..."


def check_params_files(ros_args: list[str]) -> None:
    """Check every ``--params-file`` of ``ros_args`` before rcl reads it: a regular, readable
    file within the YAML limits (size, nesting, alias expansion, no duplicate keys) whose top
    level maps node names to ``ros__parameters`` mappings. Raises :class:`ParameterFault`."""
    files = [ros_args[i + 1] for i, a in enumerate(ros_args[:-1]) if a == "--params-file"]
    if ros_args and ros_args[-1] == "--params-file":
        raise ParameterFault("--params-file: a file name must follow")
    for name in files:
        try:
            data = load_yaml(name)
        except ConfigError as exc:
            raise ParameterFault(f"--params-file {exc}") from None
        for key, section in data.items():
            if not isinstance(section, dict) or not isinstance(
                    section.get("ros__parameters", {}), dict):
                raise ParameterFault(f"--params-file {name}: {quote(key)}: expected a mapping "
                                     "with a 'ros__parameters' mapping")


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

    try:
        check_params_files(ros_args)
        rclpy.init(args=["vivride", *ros_args])
    except ParameterFault as exc:
        print(f"vivride node: refusing to start: {exc}", flush=True)
        return 2
    except RCLError as exc:  # rcl refuses an argument or a parameters file
        print(f"vivride node: refusing to start: {_rcl_message(exc)}", flush=True)
        return 2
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

