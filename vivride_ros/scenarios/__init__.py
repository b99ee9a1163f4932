"""Synthetic deck recordings with truth: the signal model (:mod:`.synth`), the named and
YAML-described scenarios (:mod:`.library`) and the MCAP + truth-sidecar writer (:mod:`.writer`).

Not storage: the writer uses :mod:`vivride_ros.bag` like any other producer of recordings.
"""
