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
# That mode's name and natural frequency, Hz, as in the bridge configuration (e.g. "V8", 0.328):
# how people name the mode. "" and NaN when bridge_mode_index is -1 (motion the bridge model
# does not have).
string bridge_mode_name
float64 bridge_mode_frequency_hz

# RMS of the vertical acceleration in the analysis band, m/s^2 (mean over sensors used).
float64 accel_rms_ms2
# Spectral dominance: energy in a narrow band around the peak / energy in the analysis band (0..1).
float64 dominance

# Sensors used for this estimate, and the displacement amplitude at each, m (same order).
string[] sensor_ids
float64[] sensor_amplitude_m

# Time the current VIV event started (state left QUIET); zero when QUIET.
builtin_interfaces/Time event_start

# --- Mode-shape check (issue 15): the measured operational deflection shape vs the bridge model.
# The measured operational deflection shape (ODS) at frequency_hz is, per sensor,
# sensor_amplitude_m * exp(i * sensor_phase_rad). It is compared with the configured shape of
# bridge_mode_index and of every configured mode near frequency_hz (README: mode-shape check).
# MAC (modal assurance criterion, 0..1, 1 = same shape) of the measured shape vs the shape of
# bridge_mode_index; NaN when not checkable (fewer than 2 sensors, an aggregate SNR below
# 20 dB, or no bridge model).
float64 shape_mac
# Normalised fit residual: chi-square of the weighted least-squares fit on that shape per degree
# of freedom (about 1 when the sensor noise explains the misfit; >> 1 when the shape does not
# fit); NaN when not checkable.
float64 shape_residual
# The best-fitting configured mode near frequency_hz (index into the bridge's modes, -1: none
# checked) and its MAC (NaN when none).
int32 best_mode_index
float64 best_mode_mac
# False when the measured shape contradicts the configured one (MAC < estimator.shape_mac_warn,
# or no configured mode at this frequency): amplitude_m and amplitude_std_m are then the
# conservative amplitude (never below the largest sensor amplitude) and the advisory says so.
bool shape_ok
# Phase of each sensor's harmonic displacement, rad in (-pi, pi], relative to the sensor with the
# largest amplitude (same order as sensor_ids): 0 or +-pi for a standing wave.
float64[] sensor_phase_rad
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
