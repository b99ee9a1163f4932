# Deck accelerometers of the default bridge (config/bridge.yaml: 1650 m span, sinusoidal modes).
# Every key of an entry (README, "Configuration files"; errors name the file and the key):
#   id             the sensor's name; the header.frame_id of its messages unless frame_id is set
#   x_m            chainage along the deck, m (0 .. the bridge's length_m)
#   axes           the axes it delivers, e.g. [z] or [x, y, z] (the vertical one is required)
# and, optional:
#   fs_hz          nominal sampling rate, Hz (at most 2000; absent: estimated from the data)
#   scale          calibration factor, raw unit -> m/s^2 (default 1; 9.80665 for a sensor in g)
#   offset         raw offset subtracted before scaling, raw unit (default 0)
#   mode_shape     the governing mode's shape value at the sensor (overrides the bridge model)
#   topic          the sensor's own input topic (default: the node's block_topic / imu_topic)
#   frame_id       header.frame_id of its messages (default: the id; on a topic of its own
#                  without frame_id, any frame_id matches)
#   type           sensor_msgs/msg/Imu, geometry_msgs/msg/AccelStamped or
#                  vivride_msgs/msg/AccelerationBlock (default: from the graph or the recording)
#   vertical_axis  the axis that points up: x, y or z, one of axes (default z)
#   vertical_sign  1, or -1 for a sensor mounted upside down (default 1)
#   gravity        whether its messages carry gravity, so its vertical axis is checked against it
#                  (default: true for Imu and AccelStamped, false for AccelerationBlock)
# Upward acceleration = (raw - offset) * scale * vertical_sign, of the vertical axis. A driver's
# IMU on a topic of its own, mounted upside down, with every key:
#   - {id: deck_l4, x_m: 425.0, axes: [x, y, z], fs_hz: 100.0, scale: 1.0, offset: 0.0,
#      mode_shape: 0.707, topic: /deck_l4/imu, frame_id: deck_l4_imu_link,
#      type: sensor_msgs/msg/Imu, vertical_axis: z, vertical_sign: -1, gravity: true}
#
# Positions 0.2, 0.5, 0.7 and 0.825 of the span: not the quarter points, which are all nodes of
# the 8-half-wave 0.328 Hz mode; with these every default mode is seen by at least one sensor
# with |psi| >= 0.59 (0.233 Hz; the others >= 0.81) and 0.276/0.328/0.381 Hz by at least three
# with |psi| >= 0.3. These are the
# sensors of the scenario recordings in bags/ (vivride_ros.scenarios.library.default_sensors). No fs_hz:
# the rate is a running estimate from the data (the bags hold 50 Hz blocks and 20 Hz Imu samples).
sensors:
  - {id: deck_1, x_m: 330.0, axes: [z]}
  - {id: deck_2, x_m: 825.0, axes: [z]}
  - {id: deck_3, x_m: 1155.0, axes: [z]}
  - {id: deck_4, x_m: 1361.25, axes: [z]}
