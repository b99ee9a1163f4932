# Parameters of the vivride node (`vivride node --ros-args --params-file config/node.yaml`).
# `vivride replay` and `vivride demo` read the same file. Regenerate after changing a default:
# `vivride node --print-params-file > config/node.yaml`. Relative topic names follow the
# node's namespace (`-r __ns:=/bridge_a`).
/**:
  ros__parameters:
    # Bridge name in messages and /diagnostics; empty: the bridge file's name
    bridge_name: ""
    # Sensors YAML (id, x_m, axes, ...); empty: the shipped config/sensors.yaml
    sensors_file: ""
    # Bridge YAML (length, modes, posted speeds); empty: config/bridge.yaml
    bridge_file: ""
    # Vehicles YAML; empty: the shipped config/vehicles.yaml
    vehicles_file: ""
    # Comfort table (.npz, `vivride comfort-table build`); empty: the shipped one
    comfort_table_file: ""
    # Input topic of vivride_msgs/AccelerationBlock
    block_topic: "vivride/acceleration"
    # Input topic of sensor_msgs/Imu (one sample per message, frame_id = sensor id)
    imu_topic: "vivride/imu"
    # Vehicle types the advisory must keep within the comfort limits
    vehicles: [sedan, truck, van, bus]
    # Lowest posted speed, km/h [1..200]
    speed_min_kmh: 40.0
    # Highest posted speed, km/h [1..200]
    speed_max_kmh: 80.0
    # Step between candidate speeds, km/h [0.5..50]
    speed_step_kmh: 5.0
    # Comfort model: precomputed table or direct deterministic simulation (one of 'table', 'simulate')
    comfort_method: "table"
    # ISO 8608 road class A..H assumed on the deck; empty: smooth road (one of '', 'A', 'B', 'C', 'D', 'E', 'F', 'G', 'H')
    road_class: "A"
    # OVTV limit, m/s^2 (ISO 2631-1: below 0.315 not uncomfortable) [0.01..5]
    ovtv_limit: 0.315
    # Motion sickness incidence limit over one crossing, percent [0.01..100]
    msi_limit_percent: 1.0
    # Closure amplitude h = coefficient / f, m (0.04/f: JTG/T 3360-01 limit for vertical VIV) [0.001..1]
    closure_coefficient_m_hz: 0.04
    # Estimates are taken as value + k sigma (frequency: +-k sigma); k [0..5]
    uncertainty_sigma: 2.0
    # Estimator and advisory update period, s [0.1..5]
    update_period_s: 5.0
    # Period of re-publishing the advisory in force, s [0.1..60]
    advisory_period_s: 2.0
    # De-escalation hold: a less restrictive advisory must hold this long, s [0..7200]
    hold_s: 300.0
    # JSON file the advisory in force is persisted to and restored from; empty: none
    state_file: ""
    # Input stamped more than this ahead of its receive time (node clock; log time offline) is refused, s [0.1..3600]
    stamp_future_tolerance_s: 5.0
    # Input stamped more than this before its receive time (node clock; log time offline) is refused, s [1..86400]
    stamp_past_tolerance_s: 60.0
    # VIV estimator (vivride_ros.estimation.TrackerParams; README: the estimator)
    estimator:
      window_s: 90.0
      band_lo_hz: 0.06
      band_hi_hz: 1.0
      amplitude_on_m: 0.03
      amplitude_off_m: 0.02
      dominance_on: 0.5
      dominance_off: 0.3
      envelope_cv_max: 0.3
      min_snr_db: 10.0
      onset_min_s: 25.0
      lock_min_s: 30.0
      release_min_s: 15.0
      quiet_min_s: 30.0
      gap_limit_s: 2.0
      stale_timeout_s: 10.0
      reorder_s: 10.0
      jitter_tolerance_s: 0.02
      min_fill: 0.9
      min_sensors: 1
      max_tracks: 6
      min_peak_ratio: 10.0
      track_gate_hz: 0.012
      track_timeout_s: 60.0
      freq_process_std_hz: 0.0002
      amp_process_rel: 0.03
      mode_match_rel_tol: 0.05
