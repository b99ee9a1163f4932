# Lock-in windows (`lockin_file`): per bridge mode, the mean wind-speed band (m/s, over the
# estimator window) and the direction sector (from, clockwise from north: clockwise from
# sector_start_deg to sector_end_deg) where VIV occurs. `vivride lockin-map EVENTS.parquet...
# --out lockin.yaml` learns such a file from catalogues, with the counts behind each window.
# This one is the V8 window of `vivride synth wind_lockin` (U_c = f D / St = 0.328 Hz x 3.6 m /
# 0.15 = 7.87 m/s, +-8 %, square across the deck from 278 deg), for the examples and tests.
deck_axis_azimuth_deg: 8.0
windows:
  - mode: V8
    speed_min_mps: 7.24
    speed_max_mps: 8.50
    sector_start_deg: 260.0
    sector_end_deg: 296.0
