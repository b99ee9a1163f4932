"""`vivride replay --out`: an MCAP holding the node's outputs beside the replayed inputs."""

from __future__ import annotations

from pathlib import Path

from ..bag.mcap_io import BagMessage, BagWriter
from ..pipeline import PipelineOutput
from ..ros import convert
from ..settings import Settings

#: Output topics as the node publishes them (default namespace).
OUT_TOPICS = {
    "/vivride/viv_state": "vivride_msgs/msg/VivState",
    "/vivride/comfort": "vivride_msgs/msg/ComfortEstimate",
    "/vivride/advisory": "vivride_msgs/msg/Advisory",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
}


class OutputRecorder:
    """Copies every input message and writes each step's outputs at the step's time."""

    def __init__(self, path: Path, settings: Settings) -> None:
        self.settings = settings
        self.bridge = settings["bridge_name"] or "bridge"
        self.writer = BagWriter(path)
        self._inputs: set[str] = set()
        for topic, type_name in OUT_TOPICS.items():
            self.writer.add_topic(topic, type_name)

    def message(self, msg: BagMessage) -> None:
        if msg.topic not in self._inputs:
            self.writer.add_topic(msg.topic, msg.type_name)
            self._inputs.add(msg.topic)
        self.writer.write(msg.topic, msg.data, msg.log_time_ns, msg.publish_time_ns)

    def step(self, out: PipelineOutput) -> None:
        t_ns = int(round(out.time_s * 1e9))
        w = self.writer
        w.write_message("/vivride/viv_state", convert.viv_state_msg(out, self.bridge), t_ns)
        if out.decision is not None and out.full_update:
            w.write_message("/vivride/comfort", convert.comfort_msg(
                out, self.bridge, self.settings["comfort_method"], self.settings["road_class"] or None), t_ns)
        if out.advisory is not None:
            w.write_message("/vivride/advisory", convert.advisory_msg(
                out.advisory, self.bridge, out.time_s, out.advisory_since_s, out.decision is None), t_ns)
        if out.full_update:
            w.write_message("/diagnostics", convert.diagnostics_msg(out, self.bridge, out.time_s,
                                                                    "vivride_replay"), t_ns)

    def close(self) -> None:
        self.writer.close()
