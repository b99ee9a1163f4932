"""MCAP reading, writing, play, record and scenario synthesis (:mod:`vivride_ros.bag.synth`)."""
