# A user-defined scenario for `vivride synth` (read by vivride_ros.scenarios.library.load_scenario_file).
# Every key but name and duration_s is optional; units are in the key names. Breakpoints are
# [t_s, value] pairs, interpolated with a smooth step between them (envelope: linear for straight
# ramps). VIV amplitudes are displacement amplitudes at the mode's antinode (m); the mode shape is
# that of the bridge mode nearest frequency_hz. A named scenario with overrides is also accepted:
#   scenario: single_mode_lockin
#   parameters: {peak_amplitude_m: 0.2, hold_s: 120, seed: 7}
name: example_event
duration_s: 600
fs_hz: 50
seed: 21
span_m: 1650
sensors:
  - {id: deck_1, x_m: 330, axes: [z]}
  - {id: deck_2, x_m: 825, axes: [z]}
  - {id: deck_3, x_m: 1155, axes: [z]}
viv:
  - frequency_hz: 0.381
    amplitude_breakpoints: [[60, 0.0], [240, 0.08], [420, 0.08], [540, 0.0]]
buffeting: {rms_ms2: 0.01, damping_ratio: 0.01}
traffic: {broadband_rms_ms2: 0.01, trucks_per_min: 1.0, truck_speed_kmh: 80}
noise_rms_ms2: 0.0005
message_type: AccelerationBlock   # or Imu, AccelStamped (with include_gravity: true, as they carry it)
faults:
  - {type: dropout, sensor_id: deck_3, t_start_s: 300, t_end_s: 330}
  # other faults: {type: spikes, sensor_id: ..., count: 5, magnitude_ms2: 20},
  # {type: saturation, sensor_id: ..., limit_ms2: 2} (clips the reported value to +-2 m/s^2;
  # with `about: gravity` to 9.81 +- 2, for Imu output with include_gravity: true),
  # {type: dead, sensor_id: ...},
  # {type: gain, sensor_id: ..., factor: -1} (mounted upside down; factor 2: calibration off 2x),
  # {type: stuck, sensor_id: ..., t_start_s: 100} (keeps publishing its last value from then on;
  # t_end_s and value_ms2 optional) and, for message_type Imu or AccelStamped,
  # {type: sideways, sensor_id: ..., axis: x} (mounted on its side: the vertical motion and
  # gravity on axis x (or y; sign: -1 for pointing down), lateral noise on z) and
  # {type: clock_offset, sensor_id: ..., offset_s: 6, t_start_s: 0} (the sensor's clock runs
  # 6 s ahead of the logging clock from t_start_s on: its stamps move, the log times do not)
