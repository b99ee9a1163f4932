# Deck accelerometers of the default bridge (config/bridge.yaml: 1650 m span, sinusoidal modes).
# Keys: id = frame_id of the sensor's messages; x_m = chainage along the deck, m (0 .. length_m);
# axes = delivered axes (z vertical, positive up, is what the VIV estimator uses).
# Optional: fs_hz nominal sampling rate, Hz; scale raw unit -> m/s^2; offset raw offset;
# mode_shape = governing-mode shape value at the sensor (overrides the bridge model).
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
