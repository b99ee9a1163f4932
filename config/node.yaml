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
    # Input topic of vivride_msgs/AccelerationBlock for the sensors without a `topic` key
    block_topic: "vivride/acceleration"
    # Input topic of sensor_msgs/Imu (one sample per message, frame_id = sensor id or its `frame_id` key) for the sensors without a `topic` key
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
    # OVTV limit, m/s^2 (ISO 2631-1: below 0.315 not uncomfortable) [0.01..5]; settable while the node runs
    ovtv_limit: 0.315
    # Motion sickness incidence limit over one crossing, percent [0.01..100]; settable while the node runs
    msi_limit_percent: 1.0
    # Closure amplitude h = coefficient / f, m (0.04/f: JTG/T 3360-01 limit for vertical VIV) [0.001..1]; settable while the node runs
    closure_coefficient_m_hz: 0.04
    # Estimates are taken as value + k sigma (frequency: +-k sigma); k [0..5]; settable while the node runs
    uncertainty_sigma: 2.0
    # Estimator and advisory update period, s [0.1..5]
    update_period_s: 5.0
    # Safety step period, s: between updates, components near a limit are re-estimated (amplitude of now) and the advisory re-decided; update_period_s must be a multiple [0.1..5]
    safety_period_s: 1.0
    # Time vehicles need to clear the deck, s: CLOSURE as soon as the closure amplitude is forecast within it; 0: bridge length / speed_min_kmh [0..3600]
    clearance_time_s: 0.0
    # A growth rate counts for the forecast when it exceeds this many of its sigmas [1..10]
    growth_sigma: 3.0
    # The closure forecast acts once the amplitude is this fraction of the closure amplitude [0..1]
    forecast_min_fraction: 0.5
    # ... and once its growth has been significant for this long, s [0..600]
    forecast_persist_s: 60.0
    # Comfort: a component not classified as VIV is judged on its amplitude of now (as a sustained lock-in), not its equivalent over the last crossing, once its growth has been significant for this long and is beyond what buffeting shows by chance, s [0..600]
    sustained_growth_s: 30.0
    # Period of re-publishing the advisory in force, s [0.1..60]; settable while the node runs
    advisory_period_s: 2.0
    # De-escalation hold: a less restrictive advisory must hold this long, s [0..7200]; settable while the node runs
    hold_s: 300.0
    # JSON file the advisory in force (and an operator override) is persisted to and restored from; empty: none
    state_file: ""
    # MCAP file the node writes every input message it receives to (the raw bytes, its receive time as log time), so `vivride replay` of it reproduces the node's advisories; empty: none
    input_record_file: ""
    # header.frame_id of every output (VivState, ComfortEstimate, Advisory, /diagnostics): the bridge's TF frame
    output_frame_id: "bridge"
    # Input stamped more than this ahead of its receive time (node clock; log time offline) is refused, s [0.1..3600]
    stamp_future_tolerance_s: 5.0
    # Input stamped more than this before its receive time (node clock; log time offline) is refused, s [1..86400]
    stamp_past_tolerance_s: 60.0
    # While a bridge mode of the band is observed by no healthy sensor (blind) the advisory cannot relax; hold: it holds, nothing more; speed_limit / closure: after blind_after_s blind, a precautionary SPEED_LIMIT (the lowest posted speed) or CLOSURE (one of 'hold', 'speed_limit', 'closure')
    blind_policy: "hold"
    # Blind this long without a break before blind_policy's precautionary restriction, s [0..86400]
    blind_after_s: 300.0
    # A sensor whose stamps lie consistently further than this from the receive clock has a clock of its own: its offset is corrected and reported (WARN); within it, stamps are used as they come, s [0.01..60]
    clock_offset_bound_s: 0.25
    # Largest sensor clock offset corrected, s; stamps consistently further off stay refused (a clock at 1970, or far ahead) [1..86400]
    clock_offset_max_s: 3600.0
    # The receive clock going back by more than this (a re-play, a restarted simulation, a stepped system clock) restarts the estimation from the new time, s [0.01..3600]
    clock_jump_back_s: 1.0
    # A state_file write that failed is retried this often while it fails, s [1..3600]
    state_retry_s: 10.0
    # Lock-in windows YAML (per bridge mode a wind-speed band and direction sector; `vivride lockin-map` learns it from a catalogue); empty: none, so no VIV watch
    lockin_file: ""
    # Under a VIV watch (the wind in a mode's lock-in window) the classifier needs this share of the persistence for that mode [0.05..1]
    wind_watch_persistence_scale: 0.25
    # A VIV watch is held this long after its wind left the lock-in window, s [0..360]
    wind_hold_s: 120.0
    # The wind statistics, VIV watches and persistence prior are computed at a full update at least this long after the last computed one (the anemometers' messages judged then, their silences reported whatever their length), else the last wind report is carried with its own time; 0: every full update, s [0..60]
    wind_update_period_s: 10.0
    # VIV estimator (vivride_ros.estimation.TrackerParams; README: the estimator);
    # those marked `runtime` can be set while the node runs
    estimator:
      window_s: 90.0
      band_lo_hz: 0.06
      band_hi_hz: 1.0
      amplitude_on_m: 0.03  # runtime
      amplitude_off_m: 0.02  # runtime
      dominance_on: 0.5  # runtime
      dominance_off: 0.3  # runtime
      envelope_cv_max: 0.3  # runtime
      min_snr_db: 10.0  # runtime
      onset_min_s: 25.0  # runtime
      lock_min_s: 30.0  # runtime
      release_min_s: 15.0  # runtime
      quiet_min_s: 30.0  # runtime
      accel_rms_on_ms2: 0.02  # runtime
      accel_rms_off_ms2: 0.014  # runtime
      damping_ratio_min: 0.005  # runtime
      persistence_slow_tau: 8.0  # runtime
      span_coherence_min: 0.95  # runtime
      span_coherence_off: 0.7  # runtime
      span_envelope_cv_max: 0.15  # runtime
      span_frequency_std_max: 0.3  # runtime
      evidence_amplitude_multiple: 2.5  # runtime
      span_min_tau: 1.0  # runtime
      gap_limit_s: 2.0
      stale_timeout_s: 10.0  # runtime
      reorder_s: 10.0
      jitter_tolerance_s: 0.02
      min_fill: 0.9
      min_sensors: 1  # runtime
      max_tracks: 6
      min_peak_ratio: 10.0
      track_gate_hz: 0.012
      track_timeout_s: 60.0
      freq_process_std_hz: 0.0002
      amp_process_rel: 0.03
      mode_match_rel_tol: 0.05
      shape_mac_warn: 0.9
      shape_mac_error: 0.5
      shape_search_rel_tol: 0.3
      guard_hi_hz: 8.0
      observability_min: 0.3
