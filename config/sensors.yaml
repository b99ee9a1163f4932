# Deck accelerometers of the default bridge (a ~1.7 km suspension bridge, config/bridge.yaml).
# Keys: id = frame_id of the sensor's messages; x_m = chainage along the deck, m (0 .. length_m);
# axes = delivered axes (z vertical, positive up, is what the VIV estimator uses).
# Optional: fs_hz nominal sampling rate, Hz; scale raw unit -> m/s^2; offset raw offset;
# mode_shape = governing mode-shape value at the sensor (overrides the bridge model).
# Positions: one-eighth, quarter, mid, three-quarter and seven-eighths of a 1700 m deck, so that
# every low vertical mode has at least two sensors away from its nodes.
sensors:
  - {id: deck_s1, x_m: 212.5, axes: [z], fs_hz: 100.0}
  - {id: deck_s2, x_m: 425.0, axes: [z], fs_hz: 100.0}
  - {id: deck_s3, x_m: 850.0, axes: [z], fs_hz: 100.0}
  - {id: deck_s4, x_m: 1275.0, axes: [z], fs_hz: 100.0}
  - {id: deck_s5, x_m: 1487.5, axes: [z], fs_hz: 100.0}
