"""`vivride dashboard`: the control room's live web view of one or more vivride nodes.

A separate process (the node stays thin)::

    ROS subscriber (live.py)  ─┐
                               ├─► DashboardModel (model.py: bounded, decimated history) ─► HTTP + SSE (server.py)
    recording reader (review.py)┘                                                         static page (static/)

* :mod:`.views`   message → plain JSON-ready dict; every optional field read with ``getattr``.
* :mod:`.history` the bounded, decimated trend history (pure, no ROS).
* :mod:`.model`   per-namespace panels: advisory log, event log, health, trend, link state.
* :mod:`.server`  stdlib ``http.server``: the page, ``/api/state`` (read-only JSON),
  ``/api/history``, ``/api/events`` (Server-Sent Events).
* :mod:`.live`    rclpy subscriptions (advisory, VIV state, /diagnostics) and liveness.
* :mod:`.review`  ``--bag``: the same model filled from a recording, shown with a time slider.

Nothing here imports rclpy except :mod:`.live` and :mod:`.review` (lazily).
"""
