"""`vivride replay --out`: an MCAP holding the node's outputs beside the replayed inputs.

Every topic is stored with the QoS its live publisher offers: the outputs as the node offers them
(the advisory reliable and transient local, depth 1), the inputs as they were recorded. So
`vivride play` of the file publishes them as the node would, and `vivride watch` gets the
advisories.
"""

from __future__ import annotations

from pathlib import Path

from ..bag.mcap_io import BagMessage, BagWriter
from ..bag.qos import dump_profiles, from_rclpy
from ..pipeline import PipelineOutput
from ..ros import convert
from ..ros.node import ADVISORY_QOS, OUTPUT_QOS
from ..settings import Settings

#: Output topics as the node publishes them (default namespace): type and offered QoS.
OUT_TOPICS = {
    "/vivride/viv_state": ("vivride_msgs/msg/VivState", OUTPUT_QOS),
    "/vivride/comfort": ("vivride_msgs/msg/ComfortEstimate", OUTPUT_QOS),
    "/vivride/advisory": ("vivride_msgs/msg/Advisory", ADVISORY_QOS),
    "/diagnostics": ("diagnostic_msgs/msg/DiagnosticArray", OUTPUT_QOS),
}
#: The wind's output topic, added when the replayed node has anemometers.
WIND_TOPIC = "/vivride/wind"


class OutputRecorder:
    """Copies every input message and writes each step's outputs at the step's time.

    ``bridge_name``: the name the node would give the bridge (:attr:`Runtime.bridge_name
    <vivride_ros.runtime.Runtime>`, so the same in messages and /diagnostics as live);
    ``input_qos``: topic -> the offered QoS text of the replayed recording's channels.
    """

    def __init__(self, path: Path, settings: Settings, bridge_name: str,
                 input_qos: dict[str, str] | None = None) -> None:
        self.settings = settings
        self.bridge = bridge_name
        self.frame_id = settings["output_frame_id"]
        self.writer = BagWriter(path)
        self._input_qos = input_qos or {}
        self._inputs: set[str] = set()
        for topic, (type_name, qos) in OUT_TOPICS.items():
            self.writer.add_topic(topic, type_name, qos=dump_profiles([from_rclpy(qos)]))

    def message(self, msg: BagMessage) -> None:
        if msg.topic not in self._inputs:
            self.writer.add_topic(msg.topic, msg.type_name, qos=self._input_qos.get(msg.topic) or None)
            self._inputs.add(msg.topic)
        self.writer.write(msg.topic, msg.data, msg.log_time_ns, msg.publish_time_ns)

    def step(self, out: PipelineOutput) -> None:
        t_ns = int(round(out.time_s * 1e9))
        w, frame = self.writer, self.frame_id
        w.write_message("/vivride/viv_state", convert.viv_state_msg(out, self.bridge, frame), t_ns)
        if out.decision is not None and out.full_update:
            w.write_message("/vivride/comfort", convert.comfort_msg(
                out, self.bridge, self.settings["comfort_method"], self.settings["road_class"] or None,
                frame), t_ns)
        if out.advisory is not None:
            w.write_message("/vivride/advisory", convert.advisory_msg(
                out.advisory, self.bridge, out.time_s, out.advisory_since_s, out.decision is None,
                frame_id=frame, blind=out.blind, unobserved_modes=out.unobserved_modes), t_ns)
        if out.full_update:
            w.write_message("/diagnostics", convert.diagnostics_msg(out, self.bridge, out.time_s,
                                                                    "vivride_replay", frame_id=frame), t_ns)
        if out.full_update and out.wind is not None:  # a node with anemometers (issue 25)
            if WIND_TOPIC not in w.topics:
                w.add_topic(WIND_TOPIC, "vivride_msgs/msg/WindState",
                            qos=dump_profiles([from_rclpy(OUTPUT_QOS)]))
            w.write_message(WIND_TOPIC, convert.wind_state_msg(out, self.bridge, frame), t_ns)

    def close(self) -> None:
        self.writer.close()
