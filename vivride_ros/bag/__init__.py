"""Storage: MCAP reading (with salvage) and rosbag2-compatible writing, QoS metadata, play and record."""
