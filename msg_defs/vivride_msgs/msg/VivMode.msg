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
