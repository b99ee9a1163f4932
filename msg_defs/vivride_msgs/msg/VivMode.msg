# One tracked vibration mode of the deck, as estimated from the deck accelerometers.

# VIV state machine of this track.
uint8 QUIET=0
uint8 ONSET=1
uint8 LOCKED=2
uint8 DECAYING=3

# Persistent track id (stable across updates while the mode is tracked).
uint32 track_id
# One of QUIET, ONSET, LOCKED, DECAYING.
uint8 state
# Human-readable state name: "quiet", "onset", "locked" or "decaying".
string state_name

# Vibration frequency, Hz, and its 1-sigma uncertainty, Hz.
float64 frequency_hz
float64 frequency_std_hz

# Vertical displacement amplitude (zero to peak) at the mode's antinode, m, and its 1-sigma
# uncertainty, m. When no mode shape is known this is the largest per-sensor amplitude.
float64 amplitude_m
float64 amplitude_std_m

# Index into the bridge configuration's list of modes this track was matched to; -1 if none.
int32 bridge_mode_index

# RMS of the vertical acceleration in the analysis band, m/s^2 (mean over sensors used).
float64 accel_rms_ms2
# Spectral dominance: energy in a narrow band around the peak / energy in the analysis band (0..1).
float64 dominance

# Sensors used for this estimate, and the displacement amplitude at each, m (same order).
string[] sensor_ids
float64[] sensor_amplitude_m

# Time the current VIV event started (state left QUIET); zero when QUIET.
builtin_interfaces/Time event_start

# --- Safety path (issue 9): the amplitude of now and the forecast --------------------------------
# Antinode amplitude at the newest sample (not at the analysis window's centre), m, and its
# 1-sigma, m, from a short support (a few cycles); NaN when not estimated (support not filled).
float64 amplitude_now_m
float64 amplitude_now_std_m
# Rate of change of that amplitude, m/s, and its 1-sigma, m/s (NaN when not estimated).
float64 growth_rate_m_s
float64 growth_rate_std_m_s
# Closure amplitude 0.04/f at this mode's frequency, m (the design-code limit; the advisory takes
# it conservatively at f - k sigma_f).
float64 closure_amplitude_m
# Smallest antinode amplitude at which the comfort model restricts traffic at this frequency, m;
# NaN if none below the closure amplitude.
float64 comfort_amplitude_m
# Forecast time until the amplitude of now reaches the closure / comfort amplitude at its growth
# rate, s: 0 when already above, NaN when not approaching (growth not significant or negative).
float64 time_to_closure_s
float64 time_to_comfort_limit_s
