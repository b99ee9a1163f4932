# The shipped sensors (config/sensors.yaml) and the two anemometers of the wind scenarios
# (`vivride synth wind_lockin`, `wind_storm`: vivride_ros.scenarios.library.DEFAULT_ANEMOMETERS).
# Anemometer keys: id, topic (its own), type (geometry_msgs/msg/Vector3Stamped in m/s, or
# geometry_msgs/msg/TwistStamped: twist.linear; optional, else from the graph or recording),
# x_m (chainage, m), height_m (above the deck, m), azimuth_deg (bearing of the anemometer's +x
# axis, clockwise from north). The vector is the air's velocity (where it blows to) in the
# anemometer's frame, right-handed with z up: with azimuth_deg 0, x points north and y west.
sensors:
  - {id: deck_1, x_m: 330.0, axes: [z]}
  - {id: deck_2, x_m: 825.0, axes: [z]}
  - {id: deck_3, x_m: 1155.0, axes: [z]}
  - {id: deck_4, x_m: 1361.25, axes: [z]}
anemometers:
  - {id: anemo_mid, topic: /deck/anemo_mid/wind, type: geometry_msgs/msg/Vector3Stamped, x_m: 825.0, height_m: 12.0, azimuth_deg: 30.0}
  - {id: anemo_east, topic: /deck/anemo_east/wind, type: geometry_msgs/msg/TwistStamped, x_m: 1155.0, height_m: 8.0, azimuth_deg: 8.0}
