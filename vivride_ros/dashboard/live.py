"""Live mode: rclpy subscriptions that feed the :class:`~.model.DashboardModel`.

Per namespace NS: ``NS/vivride/advisory`` (reliable, transient local: the advisory in force
arrives at once, also after a reconnect) and ``NS/vivride/viv_state``; once: ``/diagnostics``,
routed to panels by the bridge name in the status names. The dashboard never subscribes to the
sensor topics, so its cost does not grow with the sensor data rate.

Liveness: a few times a second the loop counts the publishers of each namespace's advisory and
state topics. A node that stops leaves the DDS graph (publishers 0: "connection lost" at once);
a node that is there but silent for ``lost_after_s`` is reported too.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from .model import DashboardModel
from .views import advisory_view, diagnostic_view, state_view, time_s


def topic(ns: str, name: str) -> str:
    """Absolute topic of ``vivride/<name>`` in namespace ``ns`` ("" = the root namespace)."""
    return (ns.rstrip("/") if ns else "") + "/vivride/" + name


class LiveSubscriber:
    """Subscribes ``node`` to every namespace's outputs and keeps the model's link state current."""

    def __init__(self, node: Any, model: DashboardModel) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from vivride_msgs.msg import Advisory, VivState

        from ..ros.node import ADVISORY_QOS, OUTPUT_QOS, TOPIC_DIAGNOSTICS

        self.node = node
        self.model = model
        self._topics: dict[str, tuple[str, str]] = {}
        for ns in model.panels:
            adv_topic, state_topic = topic(ns, "advisory"), topic(ns, "viv_state")
            self._topics[ns] = (adv_topic, state_topic)
            node.create_subscription(Advisory, adv_topic, self._guard(ns, advisory_view, model.add_advisory),
                                     ADVISORY_QOS)
            node.create_subscription(VivState, state_topic, self._guard(ns, state_view, model.add_state),
                                     OUTPUT_QOS)
        node.create_subscription(DiagnosticArray, TOPIC_DIAGNOSTICS, self._on_diagnostics, OUTPUT_QOS)

    def _guard(self, ns: str, view: Callable[[Any], dict], add: Callable[[str, dict], None]
               ) -> Callable[[Any], None]:
        def callback(msg: Any) -> None:
            try:
                v = view(msg)
            except Exception:  # noqa: BLE001 - a bad message is counted, never fatal
                self.model.reject(ns, "message")
                return
            add(ns, v)
        return callback

    def _on_diagnostics(self, msg: Any) -> None:
        try:
            stamp = time_s(msg.header.stamp)
            statuses = [diagnostic_view(s) for s in msg.status[:1024]]
        except Exception:  # noqa: BLE001
            self.model.reject(None, "diagnostics")
            return
        self.model.add_diagnostics(stamp, statuses)

    def poll(self) -> None:
        """Count the publishers of each namespace and re-judge every link."""
        for ns, (adv_topic, state_topic) in self._topics.items():
            n = self.node.count_publishers(adv_topic) + self.node.count_publishers(state_topic)
            self.model.set_publishers(ns, n)
        self.model.tick()
