"""The live vivride node: deck accelerations in, VIV state, comfort and advisories out.

Thin ROS shell over :class:`vivride_ros.pipeline.Pipeline` (the same chain ``vivride replay``
runs offline). Topics (relative names follow the node's namespace, so ``-r __ns:=/bridge_a`` moves
them; /diagnostics stays global and its statuses carry the bridge name):

* in:  every topic of the sensors file's mapping (:class:`vivride_ros.ingest.InputMap`): each
  sensor's ``topic``, and ``vivride/acceleration`` (vivride_msgs/AccelerationBlock) and
  ``vivride/imu`` (sensor_msgs/Imu) for the sensors without one; sensor_msgs/Imu,
  geometry_msgs/AccelStamped or AccelerationBlock, the type from the sensors file or, when it is
  not given, from the graph once a publisher appears — sensor-data QoS
  (best effort, keep last 16 per configured sensor, at least 50), subscribed raw and decoded by
  the decoders ``vivride replay`` uses.
* out: ``vivride/viv_state`` (VivState), ``vivride/comfort`` (ComfortEstimate) — reliable, keep
  last 10; ``vivride/advisory`` (Advisory) — reliable, transient local, depth 1: a late subscriber
  gets the advisory in force at once; published on every change and every ``advisory_period_s``;
  ``/diagnostics`` (diagnostic_msgs/DiagnosticArray) once per update. Headers carry
  ``output_frame_id``.
* service: ``vivride/set_override`` (vivride_msgs/SetOverride): an operator override of the
  advisory (:mod:`vivride_ros.override`), persisted in ``state_file``.

Parameters: numbers may be given as integer or float literals; the thresholds of
:func:`vivride_ros.settings.runtime_parameters` can be set while the node runs (validated in the
set-parameters callback, applied at the next update); the others are read-only.

Updates are driven by the data: whenever the newest sample time crosses the next multiple of
``safety_period_s`` the pipeline ticks (a full update every ``update_period_s``, a safety step
for the components near a limit in between), exactly as ``vivride replay`` does, so live and
offline runs step at the same data times. VivState follows every full update and every safety
step that re-estimated something; ComfortEstimate and /diagnostics follow full updates. A timer on the node's clock (ROS time, honouring use_sim_time)
steps anyway when no data arrived for two periods, so staleness is reported and the node never
goes quiet.

The advisory is never less restrictive than the measured motion requires, and that means, per
limit (README "Advisory"; :func:`vivride_ros.advisory.decide_crossing`): *closure* on each
component's conservative amplitude of now against 0.04/f (and its forecast within the clearance
time), classified as VIV or not; *comfort* on the motion a vehicle entering now would feel over
its crossing at each posted speed (L/v), of every component together: a sustained component (VIV,
or an established growth) at its amplitude of now, any other at its equivalent amplitude
sqrt(mean A^2) over the last crossing time (:mod:`vivride_ros.exposure`).

Only stamps within the tolerance window around the node clock (``stamp_future_tolerance_s``,
``stamp_past_tolerance_s``), once a sensor's clock offset is corrected (:mod:`vivride_ros.clock`),
drive the schedule; others are refused, counted and named. The node clock going back (a re-play
with ``--clock``) restarts the estimation in the pipeline at the first message of the new time
(as a replay of the input log does), said on /diagnostics and in the log; the advisory in force
is held, stale. A failed state_file write is an ERROR on /diagnostics, retried every
``state_retry_s``; a restarted node holds only a saved restriction, never a NORMAL.

Bad data never stops the node: it is counted and reported on /diagnostics. Bad parameters stop
it at start with a message naming the parameter (exit status 2). A damaged state file is moved
aside and salvaged (:mod:`vivride_ros.state_file`).
"""

from __future__ import annotations

import math
import re
import signal
import threading
import time
from dataclasses import replace
from typing import Any

from .env import ensure_ros_environment

ensure_ros_environment()

import rclpy  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from geometry_msgs.msg import AccelStamped, TwistStamped, Vector3Stamped  # noqa: E402
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, SetParametersResult  # noqa: E402
from rclpy.clock import Clock, ClockType, JumpThreshold  # noqa: E402
from rclpy.duration import Duration  # noqa: E402
from rclpy._rclpy_pybind11 import RCLError  # noqa: E402
from rclpy.exceptions import ParameterUninitializedException  # noqa: E402
from rclpy.lifecycle import LifecycleNodeMixin, LifecycleState, TransitionCallbackReturn  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import (  # noqa: E402
    QoSDurabilityPolicy,
    QoSHistoryPolicy,
    QoSProfile,
    QoSReliabilityPolicy,
)
from sensor_msgs.msg import Imu  # noqa: E402
from vivride_msgs.msg import AccelerationBlock, Advisory, ComfortEstimate, VivState, WindState  # noqa: E402
from vivride_msgs.srv import SetOverride  # noqa: E402

from ..advisory import AdvisoryHold, Decision  # noqa: E402
from ..config import ConfigError, load_yaml  # noqa: E402
from ..ingest import ACCEL_STAMPED, ACCELERATION_BLOCK, IMU, normalize_input_type  # noqa: E402
from ..override import Effective, OverrideRefused, Source, effective, make_override, override_from_json  # noqa: E402
from ..runtime import build_pipeline, runtime_change  # noqa: E402
from ..settings import (  # noqa: E402
    ESTIMATOR_PREFIX,
    PARAMETERS,
    Settings,
    all_defaults,
    check_value,
    ordered_with,
    runtime_parameters,
    settings_from_values,
    value_type,
)
from ..bag.input_log import InputLog, InputLogError  # noqa: E402
from ..bag.qos import from_rclpy  # noqa: E402
from ..bag.rosrun import drain  # noqa: E402
from ..state_file import held_across_restart, load_state, save_state  # noqa: E402
from ..timefmt import iso_time  # noqa: E402
from ..untrusted import quote  # noqa: E402
from ..wind.config import TWIST_STAMPED, VECTOR3_STAMPED  # noqa: E402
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
#: The wind (issue 25), published after every full update of a node with anemometers.
TOPIC_WIND = "vivride/wind"
#: Anemometer message classes by type name.
WIND_CLASSES = {VECTOR3_STAMPED: Vector3Stamped, TWIST_STAMPED: TwistStamped}
#: The spin loop looks for a stop request (SIGINT/SIGTERM) at least this often, s.
STOP_POLL_S = 0.25
SERVICE_OVERRIDE = "vivride/set_override"
#: Input message classes by type name.
INPUT_CLASSES = {ACCELERATION_BLOCK: AccelerationBlock, IMU: Imu, ACCEL_STAMPED: AccelStamped}
#: Input messages taken per callback beyond the one delivered (bounded: the timers still run).
DRAIN_BATCH = 200
#: How often input topics of unknown type are looked up in the graph, s.
DISCOVERY_PERIOD_S = 1.0
_RUNTIME = frozenset(runtime_parameters())


class ParameterFault(Exception):
    """A parameter or configuration file is invalid; the node must not start."""


def _descriptor(name: str, default: Any, managed: bool = False) -> ParameterDescriptor:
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
    # Integer literals (`-p hold_s:=300`, `hold_s: 300` in a params file) are accepted for
    # doubles: the type is not fixed by rclpy, the values are checked by settings_from_values.
    desc.dynamic_typing = isinstance(default, float)
    # (the managed node takes any parameter while unconfigured and refuses them itself later)
    desc.read_only = name not in _RUNTIME and not managed
    if name in _RUNTIME:
        desc.description += " (can be set while the node runs; applied at the next update)"
    elif managed:
        desc.description += (" (set it while the node is unconfigured: read at configure; "
                             "`vivride lifecycle cleanup` first to change it)")
    else:
        desc.description += " (read-only: restart the node to change it)"
    order = ordered_with(name)
    if order is not None:
        desc.description += f"; always {order[0]} {order[1]}"
        if name in _RUNTIME or managed:
            desc.description += (": to move one past the other, set both in one call "
                                 "(`vivride param set a=.. b=..`)")
    return desc


#: What a parameter's value must be, by its type (:func:`vivride_ros.settings.value_type`).
_KIND = {"bool": "true or false", "integer": "an integer", "double": "a number",
         "string": "a string", "string_array": "a list of names"}


class VivrideNode(Node):
    """One node per bridge: ingest -> pipeline -> publishers, with diagnostics and persistence.

    Built in phases, which the managed node (:class:`ManagedVivrideNode`) runs as its lifecycle
    transitions: the parameters declared (:meth:`_declare_parameters`); the settings validated
    and the pipeline, state file and input log loaded (:meth:`_configure`); the publishers and
    the override service opened (:meth:`_open_outputs`); the subscriptions and timers started
    (:meth:`_start_inputs`). This plain node runs them all at construction.
    """

    #: None until configured (the managed node), and again after its cleanup
    _state_file = None
    _input_log: InputLog | None = None

    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__("vivride", **node_kwargs)
        self._configure(self._declare_parameters())
        self._open_outputs()
        self._start_inputs()
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.get_logger().info(self._describe())

    def _declare_parameters(self, managed: bool = False) -> dict[str, Any]:
        """Declare every parameter (descriptors from :data:`PARAMETERS`); their values.

        A value rclpy cannot take (no type, a wrong type for an integer) raises
        :class:`ParameterFault`; the managed node (``managed``) declares the default instead and
        keeps the fault in ``_declare_faults`` for its configure to report.
        """
        values: dict[str, Any] = {}
        for name, default in all_defaults().items():
            desc = _descriptor(name, default, managed)
            try:
                self.declare_parameter(name, default, desc)
                values[name] = self.get_parameter(name).value
                continue
            except ParameterUninitializedException:
                # rcl gives an override such as `-p vehicles:=[]` no type at all
                fault = (f"parameter {name}: the value given has no type (an empty list?); give "
                         "at least one entry")
            except Exception as exc:  # rclpy raises several types for a bad override
                text = " ".join(str(exc.args[0] if exc.args else exc).split())
                fault = f"parameter {name}: must be {_KIND[value_type(default)]} ({text[:200]})"
            if not managed:
                raise ParameterFault(fault)
            self._declare_faults[name] = fault
            if self.has_parameter(name):
                self.set_parameters([Parameter(name, value=default)])
            else:
                self.declare_parameter(name, default, desc, ignore_override=True)
            values[name] = default
        return values

    def _configure(self, values: dict[str, Any]) -> None:
        """Validate the parameter ``values``, build the pipeline, restore the state file and open
        the input log. Raises :class:`ParameterFault` naming the parameter or file."""
        try:
            self.settings: Settings = settings_from_values(values, where="parameter ")
            self.runtime = build_pipeline(self.settings, resolve=self._resolve)
        except (ConfigError, ValueError) as exc:
            raise ParameterFault(str(exc)) from None
        self.pipeline = self.runtime.pipeline
        self.bridge_name = self.runtime.bridge_name
        for warning in self.runtime.warnings:  # the startup check (a layout blind to a mode,
            self.get_logger().warning(warning)  # motion the configuration leaves unseen)
        for note in self.runtime.notes:  # (frequencies judged without a mode shape)
            self.get_logger().info(f"startup check: {note}")
        self._frame_id = self.settings["output_frame_id"]
        self._state_file = self.settings.path("state_file")
        self._restored = False
        self._override = None
        self._state_problem = ""
        #: the last state_file write failed ("": it did not): the advisory in force is not
        #: persisted, and the write is retried every state_retry_s (_retry_persist)
        self._state_fault = ""
        self._state_tried_wall = -math.inf
        self._restore_state()
        # Raw subscriptions: the node decodes the CDR bytes itself with the decoders replay uses,
        # so a malformed message is one counted message, live as offline (rmw would drop it
        # unseen). Queue depth sized for the configured sensor count (bursts of every sensor).
        self._sensor_qos = sensor_qos(len(self.runtime.sensors))
        self.sensor_queue_depth = self._sensor_qos.depth
        self._subscribed: dict[str, str] = {}  # topic -> type subscribed
        self._input_subs: dict[str, Any] = {}  # topic -> its subscription
        self._input_log = None
        record = self.settings.path("input_record_file")
        if record is not None:
            try:
                self._input_log = InputLog(record)
            except InputLogError as exc:
                raise ParameterFault(str(exc)) from None
        self._input_errors: dict[str, str] = {}  # topic -> why it cannot be read
        self._discovery = self._timer = self._adv_timer = None
        self._last_output = None
        self._blind_said = False
        self._unmatched_logged = False
        self._pending_settings: Settings | None = None
        self._param_changes: list[str] = []
        self._schedule = self.pipeline.new_schedule()
        self._last_step_wall = time.monotonic()
        #: jumps of the receive clock the node has reported (the pipeline counts and restarts)
        self._jumps_seen = 0
        self._clock_jump_logged = False
        self._jump_handle = self.get_clock().create_jump_callback(
            JumpThreshold(min_forward=None, on_clock_change=False,
                          min_backward=Duration(nanoseconds=-int(self.settings["clock_jump_back_s"] * 1e9))),
            post_callback=self._on_clock_jump)
        self._advisory_stamp_s: float | None = None

    def _open_outputs(self) -> None:
        """The publishers and the override service."""
        pub = self._output_publisher
        self.pub_state = pub(VivState, TOPIC_VIV_STATE, OUTPUT_QOS)
        self.pub_comfort = pub(ComfortEstimate, TOPIC_COMFORT, OUTPUT_QOS)
        self.pub_advisory = pub(Advisory, TOPIC_ADVISORY, ADVISORY_QOS)
        self.pub_diag = pub(DiagnosticArray, TOPIC_DIAGNOSTICS, OUTPUT_QOS)
        self.pub_wind = (pub(WindState, TOPIC_WIND, OUTPUT_QOS) if self.pipeline.wind is not None
                         else None)
        self._override_service = self.create_service(SetOverride, SERVICE_OVERRIDE,
                                                     self._on_set_override)

    def _output_publisher(self, cls: Any, topic: str, qos: QoSProfile) -> Any:
        return self.create_publisher(cls, topic, qos)

    def _start_inputs(self) -> None:
        """Subscribe to the input topics (those of unknown type once the graph shows it), start
        the clock and advisory timers, and publish the advisory in force (restored or held)."""
        for entry in self.pipeline.inputs.topics.values():
            if entry.type_name is not None:
                self._subscribe(entry.topic, entry.type_name)
        self._wind_subscribed: dict[str, str] = {}  # anemometer topic -> type subscribed
        for topic, type_name in self._wind_topics().items():
            if type_name is not None:
                self._subscribe_wind(topic, type_name)
        if (len(self._subscribed) < len(self.pipeline.inputs.topics)
                or len(self._wind_subscribed) < len(self._wind_topics())):
            # On the steady clock: with use_sim_time the graph must be looked at before /clock
            # runs (a player waits for our subscriptions before it starts the clock).
            self._discovery = self.create_timer(DISCOVERY_PERIOD_S, self._discover,
                                                clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._last_step_wall = time.monotonic()
        self._timer = self.create_timer(self.settings["update_period_s"], self._on_timer)
        self._adv_timer = self.create_timer(self.settings["advisory_period_s"], self._publish_advisory)
        if self.pipeline.hold.current is not None or self._override is not None:
            self._publish_advisory()

    def _describe(self) -> str:
        return (f"vivride node for bridge '{self.bridge_name}': {len(self.runtime.sensors)} "
                f"sensors, comfort method {self.settings['comfort_method']}, inputs "
                f"{self.pipeline.inputs.describe_topics()}")

    def _resolve(self, name: str) -> str:
        try:
            return self.resolve_topic_name(name)
        except Exception as exc:  # rclpy's InvalidTopicNameException and friends
            raise ConfigError(f"topic {name!r}: not a valid ROS topic name ({exc})") from None

    # -- inputs ---------------------------------------------------------------------------------
    def _subscribe(self, topic: str, type_name: str) -> None:
        """Subscribe to an input topic with its message type (sensor-data QoS).

        The callback also takes what is already queued on the subscription (up to
        :data:`DRAIN_BATCH` messages): the executor's cost per callback would otherwise limit a
        100 Hz Imu stack to a few topics before the best-effort queues overflow.
        """
        cls = INPUT_CLASSES[type_name]
        log = self._input_log
        if log is not None:
            log.add_topic(topic, type_name, from_rclpy(self._sensor_qos))
        if type_name == ACCELERATION_BLOCK:
            def handle(data: bytes) -> None:
                self._on_block(topic, data)
        else:
            def handle(data: bytes) -> None:
                self._on_vector(topic, type_name, data)
        sub: Any = None

        def cb(data: bytes) -> None:
            handle(data)
            drain(sub, lambda m, _info: handle(m), True, DRAIN_BATCH)

        sub = self.create_subscription(cls, topic, cb, self._sensor_qos, raw=True)
        self._input_subs[topic] = sub
        self._subscribed[topic] = type_name
        self.pipeline.inputs.set_type(topic, type_name)

    def _wind_topics(self) -> dict[str, str | None]:
        """The anemometer topics (absolute) and their types (None: from the graph)."""
        return {} if self.pipeline.wind is None else self.pipeline.wind.input.topics

    def _subscribe_wind(self, topic: str, type_name: str) -> None:
        """Subscribe to an anemometer topic (sensor-data QoS, raw: decoded by the wind branch's
        decoders, as in replay; never a data time of the step schedule)."""
        log = self._input_log
        if log is not None:
            log.add_topic(topic, type_name, from_rclpy(self._sensor_qos))
        add = self.pipeline.add_serialized_wind
        sub: Any = None

        def handle(data: bytes) -> None:
            add(data, topic, type_name, self._receive(topic, data))

        def cb(data: bytes) -> None:
            handle(data)
            drain(sub, lambda m, _info: handle(m), True, DRAIN_BATCH)

        sub = self.create_subscription(WIND_CLASSES[type_name], topic, cb, self._sensor_qos,
                                       raw=True)
        self._input_subs[topic] = sub
        self._wind_subscribed[topic] = type_name
        self.pipeline.wind.input.set_type(topic, type_name)  # type: ignore[union-attr]

    def _discover_topics(self, graph: dict[str, list[str]], topics: Any, subscribed: dict[str, str],
                         classes: dict[str, Any], subscribe: Any, what: str) -> None:
        """Subscribe to each of ``topics`` not ``subscribed`` yet whose publisher shows a type
        of ``classes`` in the graph (``what``: "input" or "anemometer", for the log)."""
        for topic in topics:
            if topic in subscribed or topic not in graph:
                continue
            types = [normalize_input_type(t) for t in graph[topic]]
            usable = [t for t in types if t in classes]
            if usable:
                self._input_errors.pop(topic, None)
                subscribe(topic, usable[0])
                self.get_logger().info(f"{what} {topic}: subscribed as {usable[0]} (type from the graph)")
            elif topic not in self._input_errors:
                self._input_errors[topic] = (f"{topic} carries {', '.join(types)}, not one of "
                                             f"{', '.join(classes)}")
                self.get_logger().error(f"{what} {self._input_errors[topic]}: not read")

    def _discover(self) -> None:
        """Subscribe to the input topics whose type was not configured once a publisher shows it."""
        graph = dict(self.get_topic_names_and_types())
        self._discover_topics(graph, self.pipeline.inputs.topics, self._subscribed, INPUT_CLASSES,
                              self._subscribe, "input")
        self._discover_topics(graph, self._wind_topics(), self._wind_subscribed, WIND_CLASSES,
                              self._subscribe_wind, "anemometer")
        if (self._discovery is not None and len(self._subscribed) == len(self.pipeline.inputs.topics)
                and len(self._wind_subscribed) == len(self._wind_topics())):
            self.destroy_timer(self._discovery)
            self._discovery = None

    # -- persistence ----------------------------------------------------------------------------
    def _restore_state(self) -> None:
        if self._state_file is None:
            return
        cfg = self.settings.advisory_config()
        loaded = load_state(self._state_file, self.settings["hold_s"], cfg.speed_min_kmh,
                            cfg.speed_max_kmh, extra_keys=("override",))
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
        self._restore_override(loaded.extras)
        hold = held_across_restart(loaded.hold)
        if hold is not None:
            assert hold.current is not None
            self.pipeline.hold = hold
            self._restored = True
            if loaded.valid:
                self.get_logger().warning(
                    f"restored advisory {hold.current.level.name} from {self._state_file}; it "
                    "holds until confirmed or changed by a fresh estimate")
        elif loaded.hold is not None and loaded.hold.current is not None:
            self.get_logger().info(
                f"state_file {self._state_file}: the saved NORMAL is not held (only a "
                "restriction is held across a restart: a NORMAL may be older than a restriction "
                "whose save failed); no advisory until fresh data founds one")

    def _restore_override(self, data: Any) -> None:
        """The state file's ``"override"`` entry (its own validation; a bad one is dropped)."""
        try:
            ov = override_from_json(data.get("override") if isinstance(data, dict) else None,
                                    self.settings.advisory_config(self.runtime.bridge.length_m))
        except ValueError as exc:
            self.get_logger().error(f"state_file {self._state_file}: override not restored ({exc})")
            return
        if ov is None:
            return
        if not ov.active(self._now_s()):
            self.get_logger().info(f"state_file: the override {ov.decision.level.name} by "
                                   f"{ov.operator} has expired; not restored")
            return
        self._override = ov
        self.get_logger().warning(
            f"restored operator override {ov.decision.level.name} by {ov.operator} "
            f"({ov.reason}), expires at {iso_time(ov.expires_s)}")

    def _persist_state(self) -> None:
        """Save the advisory in force (and the override); a failure is kept for /diagnostics
        (ERROR), said in the log once until a write succeeds again, and retried
        (:meth:`_retry_persist`)."""
        if self._state_file is None:
            return
        self._state_tried_wall = time.monotonic()
        try:
            save_state(self._state_file, self.pipeline.hold,
                       {"override": None if self._override is None else self._override.to_json()})
        except OSError as exc:
            if not self._state_fault:
                self.get_logger().error(
                    f"state_file {self._state_file}: cannot write ({exc.strerror or exc}); the "
                    f"advisory in force is not persisted (retried every "
                    f"{self.settings['state_retry_s']:g} s)")
            self._state_fault = f"cannot write ({exc.strerror or exc})"[:200]
            return
        if self._state_fault:
            self.get_logger().info(f"state_file {self._state_file}: written again; the advisory "
                                   "in force is persisted")
            self._state_fault = ""

    def _retry_persist(self) -> None:
        """A failed state_file write again, every ``state_retry_s`` while it fails."""
        if self._state_fault and (time.monotonic() - self._state_tried_wall
                                  >= self.settings["state_retry_s"]):
            self._persist_state()

    @property
    def state_persisted(self) -> bool:
        """Whether the advisory in force is saved in the state file."""
        return self._state_file is not None and not self._state_fault

    # -- ingest ---------------------------------------------------------------------------------
    def _received_s(self) -> float | None:
        """The node clock as the receive time of input (None while sim time has not started:
        stamps cannot be judged then)."""
        ns = self.get_clock().now().nanoseconds
        return ns * 1e-9 if ns > 0 else None

    def _receive(self, topic: str, data: bytes) -> float | None:
        """The receive time of one input message (:meth:`_received_s`), after it was written to
        the input log (with that time, so a replay of the log judges its stamp alike)."""
        received = self._received_s()
        if self._input_log is not None:
            self._input_log.write(topic, data, received)
        return received

    def _on_block(self, topic: str, data: bytes) -> None:
        """One serialized AccelerationBlock received on ``topic``."""
        t_last = self.pipeline.add_serialized_block(data, topic, received_s=self._receive(topic, data))
        if self.pipeline.receive_clock.jumps != self._jumps_seen:
            self._clock_restarted()
        if t_last is not None:
            self._data_time(t_last)

    def _on_vector(self, topic: str, type_name: str, data: bytes) -> None:
        """One serialized sensor_msgs/Imu or geometry_msgs/AccelStamped received on ``topic``."""
        t = self.pipeline.add_serialized_vector(data, topic, type_name,
                                                received_s=self._receive(topic, data))
        if self.pipeline.receive_clock.jumps != self._jumps_seen:
            self._clock_restarted()
        if t is not None:
            self._data_time(t)

    # -- the clock going back -------------------------------------------------------------------
    def _on_clock_jump(self, jump: Any) -> None:
        """rcl: the node clock went back (``/clock`` of a re-play, a restarted simulation, a
        stepped clock). Said at once; the pipeline restarts at the first message (or clock
        step) of the new time, exactly as a replay of the input log does."""
        self._clock_jump_logged = True
        back = -jump.delta.nanoseconds * 1e-9
        self.get_logger().error(
            f"the node clock went back {back:.3f} s (a re-play, a restarted simulation or a "
            "stepped clock): the estimation restarts from the new time; the advisory in force "
            "is held (stale) until the restarted estimator has evidence")

    def _clock_restarted(self) -> None:
        """The pipeline saw the receive clock go back and restarted its estimation."""
        rc = self.pipeline.receive_clock
        self._jumps_seen = rc.jumps
        self._last_output = None  # the advisory in force is stale until a fresh decision
        self._advisory_stamp_s = None
        jump = rc.last_jump
        text = "" if jump is None else (f" {jump[0] - jump[1]:.3f} s, from {jump[0]:.3f} to "
                                        f"{jump[1]:.3f} s")
        if self._clock_jump_logged:
            self._clock_jump_logged = False
            self.get_logger().error(f"estimation restarted: the receive clock went back{text}")
        else:
            self.get_logger().error(
                f"the receive clock went back{text} (a re-play, a restarted simulation or a "
                "stepped clock): estimation restarted from the new time; the advisory in force "
                "is held (stale) until the restarted estimator has evidence")
        self._publish_advisory()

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
        """No data-driven step for two periods: step on the node's clock to report staleness
        (a clock that went back meanwhile restarts the estimation first)."""
        now_wall = time.monotonic()
        if now_wall - self._last_step_wall >= 2.0 * self.settings["update_period_s"]:
            now = self._now_s()
            if self._input_log is not None:  # (so a replay of the log steps here too)
                self._input_log.write_clock_step(now)
            if now > 0 and self.pipeline.note_receive_time(now):
                self._clock_restarted()
            self._step(now, from_timer=True)

    def _step(self, t_s: float, from_timer: bool = False) -> None:
        self._last_step_wall = time.monotonic()
        self._apply_pending_settings()
        self._retry_persist()
        out = self.pipeline.step(t_s) if from_timer else self.pipeline.tick(t_s)
        if out is None:  # a safety step with nothing near a limit: nothing to publish
            return
        was_blind = self._last_output is not None and self._last_output.blind
        self._last_output = out
        frame = self._frame_id
        self.pub_state.publish(convert.viv_state_msg(out, self.bridge_name, frame))
        if out.full_update and self.pub_wind is not None and out.wind is not None:
            self.pub_wind.publish(convert.wind_state_msg(out, self.bridge_name, frame))
        if out.decision is not None and out.full_update:
            self.pub_comfort.publish(convert.comfort_msg(out, self.bridge_name,
                                                         self.settings["comfort_method"],
                                                         self.settings["road_class"] or None, frame))
            self._restored = False
        self._log_unmatched_once()
        if out.advisory_changed:
            self._advisory_stamp_s = t_s
            self._publish_advisory()
            self._persist_state()
            adv = out.advisory
            assert adv is not None
            self.get_logger().info(f"advisory {adv.level.name}: {adv.reason}")
        elif out.blind != was_blind:
            self._publish_advisory()  # the blind flag and the reason change at once
        said = out.blind and not out.stale  # (warming up is said by the stale estimate)
        if out.full_update and said != self._blind_said:
            self._blind_said = said
            if said:
                self.get_logger().error(f"{self.pipeline.blind_status.text}: the advisory cannot "
                                        f"relax on the data (blind_policy "
                                        f"{self.settings['blind_policy']})")
            else:
                self.get_logger().info("every bridge mode of the band is observed again")
        if not out.full_update:
            return
        extra = [self._node_status(from_timer), self._advisory_status()]
        self.pub_diag.publish(convert.diagnostics_msg(out, self.bridge_name, t_s, self.get_name(), extra,
                                                      frame_id=frame))

    def _node_status(self, from_timer: bool) -> tuple[str, str, str, dict[str, Any]]:
        """/diagnostics status of the node itself: input refused or unreadable, schedule gaps,
        state file, runtime parameter changes."""
        c = self.pipeline.counters
        sched = self._schedule
        refused = c["decode_errors"] + c["stamp_rejected"]
        parts, level = [], "OK"
        if refused:
            level = "WARN"
            parts.append(f"{c['decode_errors']} message(s) not decodable, "
                         f"{c['stamp_rejected']} stamped outside the plausible window around "
                         "the node clock (ignored by the step schedule)")
        if self._input_errors:
            level = "ERROR"
            parts.extend(self._input_errors.values())
        if self._state_problem:
            level = "WARN" if level == "OK" else level
            parts.append(f"state file was invalid: {self._state_problem[:200]}")
        if self._state_fault:
            level = "ERROR"
            parts.append(f"state_file {self._state_file}: {self._state_fault}: the advisory in "
                         f"force is not persisted (a restart would not hold it); retried every "
                         f"{self.settings['state_retry_s']:g} s")
        jump = self.pipeline.restart_unconfirmed
        if jump is not None:
            level = "ERROR"
            parts.append(f"the receive clock went back {jump[0] - jump[1]:.3f} s: estimation "
                         "restarted, the advisory in force held (stale) until a full window")
        log = self._input_log
        if log is not None and log.fault:
            level = "ERROR"
            parts.append(f"input_record_file {log.path}: {log.fault}")
        if self.runtime.warnings:  # the startup check: a layout fault stays until fixed
            level = "WARN" if level == "OK" else level
            parts.extend(self.runtime.warnings)
        parts.append("no input data: stepping on the clock" if from_timer else "running")
        return ("node", level, "; ".join(parts),
                {"decode_errors": c["decode_errors"], "stamp_rejected": c["stamp_rejected"],
                 "stamp_rejected_ids": ",".join(self.pipeline._stamp_ids),
                 "schedule_gaps": sched.gap_count, "schedule_skipped_steps": sched.skipped_steps,
                 "sensor_queue_depth": self.sensor_queue_depth,
                 "restored_state": self._restored, "state_file_problem": self._state_problem[:200],
                 "state_persisted": self.state_persisted, "state_file_fault": self._state_fault,
                 "clock_jumps": self.pipeline.receive_clock.jumps,
                 "clock_steps": int(from_timer), "input_topics": ",".join(self._subscribed),
                 "input_log_messages": 0 if self._input_log is None else self._input_log.messages,
                 "parameter_changes": "; ".join(self._param_changes[-5:]),
                 "startup_warnings": len(self.runtime.warnings)})

    def _log_unmatched_once(self) -> None:
        """Input that matches no sensor: said once through the ROS logger (always on /diagnostics)."""
        inputs = self.pipeline.inputs
        if self._unmatched_logged or not inputs.unmatched_messages:
            return
        self._unmatched_logged = True
        if inputs.matched_messages:
            self.get_logger().warning("input matches no configured sensor: " + inputs.unmatched_text())
        else:
            self.get_logger().error("no configured sensor got data: " + inputs.unmatched_text())

    # -- advisory and operator override ---------------------------------------------------------
    def _effective(self) -> Effective:
        """The advisory to publish: the operator override merged with the automatic one."""
        now = self._now_s()
        eff = effective(self._override, self.pipeline.advisory_in_force(), now)
        if eff.ended:
            self._end_override(eff.ended, now)
            eff = effective(None, self.pipeline.advisory_in_force(), now)
        return eff

    def _end_override(self, why: str, now_s: float) -> None:
        """The override ended (expired, cleared, overtaken): the automatic advisory governs.

        With no automatic advisory yet, the override's level is held as a restored one would
        be: stale, escalating at once, relaxing only after ``hold_s`` of fresh data.
        """
        ov, self._override = self._override, None
        if ov is not None and self.pipeline.hold.current is None:
            held = ov.decision.to_json()
            held["reason"] = (f"held from the ended operator override ({ov.reason}): no automatic "
                              "estimate yet")
            self.pipeline.hold = AdvisoryHold.from_json({"current": held, "since_s": now_s},
                                                        hold_s=self.settings["hold_s"])
            self._restored = True
        self.get_logger().warning(f"operator override ended: {why}")
        self._persist_state()

    def _advisory_status(self) -> tuple[str, str, str, dict[str, Any]]:
        """/diagnostics ``advisory``: who decides, and the automatic decision underneath."""
        eff = self._effective()
        auto = self.pipeline.hold.current
        auto_text = "none yet" if auto is None else f"{auto.level.name} ({auto.reason})"
        values: dict[str, Any] = {"source": eff.source.name,
                                  "automatic_level": "none" if auto is None else auto.level.name,
                                  "automatic_reason": "" if auto is None else auto.reason}
        ov = eff.override
        if ov is None:
            return ("advisory", "OK", f"automatic: {auto_text}", values)
        values.update(override_level=ov.decision.level.name, operator=ov.operator,
                      override_reason=ov.reason, override_expires_s=f"{ov.expires_s:.3f}")
        return ("advisory", "WARN",
                f"operator override {ov.decision.level.name} by {ov.operator} ({ov.reason}) until "
                f"{iso_time(ov.expires_s)}; in force: {eff.source.name}; automatic: {auto_text}", values)

    def _on_set_override(self, request: Any, response: Any) -> Any:
        """vivride/set_override: set or clear the operator override (logged, persisted)."""
        now = self._now_s()
        log = self.get_logger()
        if request.clear:
            old = self._override
            if old is None:
                response.success, response.message = True, "no override in force"
            else:
                self._end_override(f"cleared by request (was {old.decision.level.name} by {old.operator})", now)
                response.success, response.message = True, f"cleared the override {old.decision.level.name} by {old.operator}"
        elif now <= 0:
            response.success = False
            response.message = "the node's clock has not started (use_sim_time without /clock): no override"
        else:
            auto = self.pipeline.hold.current
            try:
                ov = make_override(int(request.level), request.reason, float(request.duration_s),
                                   request.operator_name, now, auto, self.settings.advisory_config(self.runtime.bridge.length_m),
                                   float(request.min_speed_kmh), float(request.max_speed_kmh),
                                   bool(request.confirm_release))
            except OverrideRefused as exc:
                response.success, response.message = False, f"refused: {exc}"
                log.warning(f"operator override refused: {exc}")
            else:
                self._override = ov
                what = (f"{ov.decision.level.name} by {ov.operator} for {float(request.duration_s):g} s "
                        f"({ov.reason})")
                if ov.release_ceiling is not None:
                    log.warning(f"operator {ov.operator} RELEASED the automatic "
                                f"{ov.release_ceiling.name} (confirmed): override {what}")
                else:
                    log.warning(f"operator override {what}")
                self._persist_state()
                response.success, response.message = True, f"override {what}"
        msg = self._publish_advisory()
        if msg is not None:
            response.advisory = msg
        return response

    def _publish_advisory(self, not_monitoring: str = "") -> Advisory | None:
        """Publish the advisory in force (None when there is none yet). ``not_monitoring``: why
        the node stops reading its inputs (the managed node's deactivate or shutdown): the
        advisory is published held and stale, its reason saying so, as the last message a late
        subscriber of the transient-local topic gets."""
        eff = self._effective()
        adv: Decision | None = eff.decision
        if adv is None:
            return None
        hold = self.pipeline.hold
        out = self._last_output
        stale = self._restored or out is None or out.decision is None
        if not_monitoring:
            adv = replace(adv, reason=f"{not_monitoring}: {adv.reason}")
            stale = True
        ov = eff.override
        if eff.source == Source.MANUAL and ov is not None:
            stamp, since = self._now_s(), ov.set_s
        else:
            stamp = self._advisory_stamp_s if self._advisory_stamp_s is not None else self._now_s()
            since = hold.since_s if math.isfinite(hold.since_s) else 0.0
        blind = self.pipeline.blind_status
        msg = convert.advisory_msg(adv, self.bridge_name, stamp, since, stale, self._frame_id,
                                   int(eff.source), ov.operator if ov else "",
                                   ov.expires_s if ov else math.nan, blind.blind, blind.unobserved,
                                   self.state_persisted)
        self.pub_advisory.publish(msg)
        return msg

    # -- runtime parameters ---------------------------------------------------------------------
    def _on_set_parameters(self, params: list[Any]) -> SetParametersResult:
        """Validate a runtime change as at start; it applies at the next update."""
        ours = {p.name: p.value for p in params if p.name in all_defaults()}
        if not ours:
            return SetParametersResult(successful=True)
        base = self._pending_settings or self.settings
        try:
            new = runtime_change(self.runtime, base, ours)
        except ConfigError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        self._pending_settings = new
        text = ", ".join(f"{k}={v!r}" for k, v in ours.items())
        self._param_changes.append(text)
        self.get_logger().info(f"parameters changed: {text} (applied at the next update)")
        return SetParametersResult(successful=True)

    def _apply_pending_settings(self) -> None:
        new, self._pending_settings = self._pending_settings, None
        if new is None:
            return
        self.pipeline.reconfigure(new.advisory_config(self.runtime.bridge.length_m), new.tracker)
        if new["advisory_period_s"] != self.settings["advisory_period_s"]:
            self._adv_timer.timer_period_ns = int(new["advisory_period_s"] * 1e9)
        self.settings = new

    def shutdown(self) -> None:
        """Persist the advisory in force and finish the input log (called on SIGINT/SIGTERM)."""
        self._persist_state()
        if self._input_log is not None:
            self._input_log.close()


class ManagedVivrideNode(LifecycleNodeMixin, VivrideNode):
    """``vivride node --managed``: the same node as a ROS 2 managed (lifecycle) node.

    It runs :class:`VivrideNode`'s phases as the transitions (``vivride lifecycle``):

    * unconfigured (at start): the parameters are declared, nothing is loaded; every parameter
      can be set (each value is judged alone; together at configure).
    * configure: validates the parameters and loads the files, the state file and the input log,
      opens the publishers and the override service -> inactive. A failure names the parameter
      or file on the log (``configure failed: ...``) and stays unconfigured.
    * activate: subscribes to the inputs, starts the timers, publishes the advisory in force
      -> active (the plain node's steady state).
    * deactivate: unsubscribes and stops the timers; the pipeline, the hold and the override are
      kept. The advisory in force is published one last time held and stale ("node inactive
      (not monitoring)"), which is what a late subscriber of the transient-local advisory topic
      gets while the node is inactive; after activate it stays stale until a fresh estimate.
    * cleanup: persists the state file, closes the input log and the outputs -> unconfigured.
    * shutdown (from any state): as cleanup (an active node first publishes its advisory as not
      monitoring); the process then exits.

    While configured, only the runtime parameters change (as on the plain node); the others are
    refused with the way to change them (cleanup, set, configure).
    """

    #: the advisory's reason prefix while the node does not read its inputs
    INACTIVE = "node inactive (not monitoring; advisory held)"
    SHUT_DOWN = "node shut down (not monitoring; advisory held)"

    def __init__(self, **node_kwargs: Any) -> None:
        Node.__init__(self, "vivride", **node_kwargs)
        LifecycleNodeMixin.__init__(self)
        self.settings = None  # type: ignore[assignment]  (unconfigured)
        self.finalized = False  # the shutdown transition ran: the process may end
        self._active = False
        self._declare_faults: dict[str, str] = {}
        self._declare_parameters(managed=True)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        srv = self._service_change_state
        inner = srv.callback

        def change_state(request: Any, response: Any) -> Any:
            try:
                return inner(request, response)
            except Exception as exc:  # a transition id not valid from this state
                self.get_logger().warning(f"change_state refused: {quote(str(exc), 200)}")
                response.success = False
                return response

        srv.callback = change_state
        self.get_logger().info("vivride managed node: unconfigured (`vivride lifecycle configure`)")

    def _output_publisher(self, cls: Any, topic: str, qos: QoSProfile) -> Any:
        return self.create_lifecycle_publisher(cls, topic, qos)

    # -- transitions ----------------------------------------------------------------------------
    def _transition(self, name: str, work: Any) -> TransitionCallbackReturn:
        """Run ``work``; a fault is logged as ``<name> failed: <why>`` (the text `vivride
        lifecycle` prints) and is a FAILURE, never an exception out of the transition."""
        try:
            work()
        except ParameterFault as exc:
            self.get_logger().error(f"{name} failed: {exc}")
            return TransitionCallbackReturn.FAILURE
        except Exception as exc:  # noqa: BLE001  (a transition must answer)
            self.get_logger().error(f"{name} failed: {type(exc).__name__}: {quote(str(exc), 300)}")
            return TransitionCallbackReturn.FAILURE
        return TransitionCallbackReturn.SUCCESS

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        def configure() -> None:
            if self._declare_faults:
                raise ParameterFault("; ".join(self._declare_faults.values()))
            try:
                self._configure({n: self.get_parameter(n).value for n in all_defaults()})
                self._open_outputs()
            except BaseException:
                self._unload(persist=False)  # (a state file restored half way stays as it is)
                raise
            self.get_logger().info("configured: " + self._describe())

        return self._transition("configure", configure)

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        def activate() -> None:
            LifecycleNodeMixin.on_activate(self, state)  # the publishers publish from now on
            self._active = True
            self._start_inputs()
            self.get_logger().info(f"active: reading {', '.join(self._subscribed) or 'no topic yet'}")

        return self._transition("activate", activate)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        def deactivate() -> None:
            self._stop_inputs(self.INACTIVE)
            LifecycleNodeMixin.on_deactivate(self, state)
            self.get_logger().info("inactive: inputs unsubscribed; the advisory in force is held")

        return self._transition("deactivate", deactivate)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        def cleanup() -> None:
            self._unload()
            self.get_logger().info("unconfigured: state persisted, outputs closed")

        return self._transition("cleanup", cleanup)

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        def shutdown() -> None:
            if self._active:
                self._stop_inputs(self.SHUT_DOWN)
            self._unload()
            self.finalized = True
            self.get_logger().info("finalized: the node exits")

        return self._transition("shutdown", shutdown)

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._unload()
        return TransitionCallbackReturn.SUCCESS

    def _stop_inputs(self, why: str) -> None:
        """Unsubscribe and stop the timers; publish the advisory in force as not monitoring
        (``why``), persist it; it is held, stale until a fresh estimate after activation."""
        for sub in self._input_subs.values():
            self.destroy_subscription(sub)
        self._input_subs.clear()
        self._subscribed.clear()
        self._wind_subscribed.clear()
        for timer in (self._discovery, self._timer, self._adv_timer):
            if timer is not None:
                self.destroy_timer(timer)
        self._discovery = self._timer = self._adv_timer = None
        self._active = False
        self._restored = True  # held: not confirmed by data until a fresh estimate
        self._publish_advisory(not_monitoring=why)
        self._persist_state()

    def _unload(self, persist: bool = True) -> None:
        """Back to unconfigured: the state persisted, the input log closed, the outputs and the
        pipeline dropped (also after a configure that failed half way)."""
        if persist and getattr(self, "pipeline", None) is not None:
            self._persist_state()
        if self._input_log is not None:
            self._input_log.close()
            self._input_log = None
        for attr in ("pub_state", "pub_comfort", "pub_advisory", "pub_diag", "pub_wind"):
            pub = getattr(self, attr, None)
            if pub is not None:
                self.destroy_lifecycle_publisher(pub)
                setattr(self, attr, None)
        srv = getattr(self, "_override_service", None)
        if srv is not None:
            self.destroy_service(srv)
            self._override_service = None
        jump = getattr(self, "_jump_handle", None)
        if jump is not None:  # (a configure registers it again)
            jump.unregister()
            self._jump_handle = None
        self.settings = None  # type: ignore[assignment]
        self.runtime = self.pipeline = None  # type: ignore[assignment]
        self._state_file = None

    # -- parameters -----------------------------------------------------------------------------
    def _on_set_parameters(self, params: list[Any]) -> SetParametersResult:
        """Unconfigured: any parameter, each value judged alone (together at configure).
        Configured: the runtime parameters as on the plain node; the others refused."""
        ours = {p.name: p.value for p in params if p.name in all_defaults()}
        if self.settings is not None:
            fixed = [n for n in ours if n not in _RUNTIME]
            if fixed:
                return SetParametersResult(successful=False, reason=(
                    f"{fixed[0]}: cannot change while the node is configured (it sizes buffers, "
                    "topics or models built at configure): `vivride lifecycle cleanup`, set it, "
                    "then `vivride lifecycle configure`"))
            return super()._on_set_parameters(params)
        for name, value in ours.items():
            try:
                check_value(name, value)
            except ConfigError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        for name in ours:
            self._declare_faults.pop(name, None)
        return SetParametersResult(successful=True)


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


def run_node(ros_args: list[str], managed: bool = False) -> int:
    """Start the node with ``ros_args`` (everything after --ros-args) and spin until shutdown
    (``managed``: a :class:`ManagedVivrideNode`, until its shutdown transition too)."""
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    try:
        check_params_files(ros_args)
        rclpy.init(args=["vivride", *ros_args], signal_handler_options=SignalHandlerOptions.NO)
    except ParameterFault as exc:
        print(f"vivride node: refusing to start: {exc}", flush=True)
        return 2
    except RCLError as exc:  # rcl refuses an argument or a parameters file
        print(f"vivride node: refusing to start: {_rcl_message(exc)}", flush=True)
        return 2
    try:
        node = ManagedVivrideNode() if managed else VivrideNode()
    except ParameterFault as exc:
        print(f"vivride node: refusing to start: {exc}", flush=True)
        rclpy.try_shutdown()
        return 2
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    # SIGINT and SIGTERM set a flag that the spin loop reads at least every STOP_POLL_S. rclpy's
    # own handlers (which shut the context down and wake the wait set) missed a SIGTERM now and
    # then while the executor waited with no timer due (sim time without /clock): 4 hangs in 14
    # starts. A Python handler runs once the bounded wait returns, so the stop is never lost.
    stop = threading.Event()

    def on_signal(_signum: int, _frame: Any) -> None:
        stop.set()

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, on_signal)
    try:
        while not stop.is_set() and rclpy.ok() and not getattr(node, "finalized", False):
            executor.spin_once(timeout_sec=STOP_POLL_S)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0

