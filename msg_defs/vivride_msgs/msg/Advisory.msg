# Traffic advisory for one bridge. Published reliable + transient-local: a late subscriber gets
# the current advisory at once. Published on every change and periodically.

uint8 NORMAL=0
uint8 SPEED_LIMIT=1
uint8 CLOSURE=2

# stamp: time of the decision.
std_msgs/Header header
string bridge

# One of NORMAL, SPEED_LIMIT, CLOSURE, and its name ("NORMAL", "SPEED_LIMIT", "CLOSURE").
uint8 level
string level_name

# Recommended speed band for all vehicle types, km/h: the posted range when NORMAL, the allowed
# band when SPEED_LIMIT, NaN when CLOSURE.
float64 min_speed_kmh
float64 max_speed_kmh

# Per vehicle type limits.
VehicleLimit[] vehicle_limits

# Human-readable reason: what was seen and why, naming the input that decided: for comfort (over
# a crossing, every component together) e.g. "VIV 0.328 Hz: 0.105 m now (conservative): keep
# 45-80 km/h (MSI 1.02 % > 1 % for bus at 40 km/h)" or "deck motion 0.557 Hz: 0.031 m now,
# 0.014 m equivalent over a 74 s crossing (conservative; not classified as VIV): comfort limits
# met at all posted speeds"; for closure (on the amplitude of now) e.g. "deck motion 0.381 Hz,
# 0.208 m (conservative; not yet classified as VIV) exceeds the closure amplitude 0.105 m".
# While a relaxation is held back by hold_s the reason says so and gives both: "held (300 s
# hold): <the reason of the decision in force>; now: <the reason of the newest decision>".
string reason

# The VIV estimate that caused the advisory: frequency, Hz; antinode amplitude, m; closure
# amplitude limit at that frequency, m. Under a hold (above) they are those of the held decision
# (the most restrictive within hold_s), not of the motion measured now (the reason's "now:").
float64 frequency_hz
float64 amplitude_m
float64 closure_amplitude_m

# Time since which this level holds.
builtin_interfaces/Time since

# True when sensor data is stale: the advisory is the last one held, not a fresh decision.
bool stale_data

# --- Operator override (issue 10): who decided the advisory in force --------------------------
uint8 AUTOMATIC=0
uint8 MANUAL=1
# AUTOMATIC: the node's decision from the measured motion; MANUAL: an operator's override
# (vivride_msgs/srv/SetOverride), whose reason is then `reason`. While an override is in force as
# a floor, a more restrictive automatic decision is published with source AUTOMATIC.
uint8 source
# "AUTOMATIC" or "MANUAL".
string source_name
# The operator who set the override in force; empty when none is. (Not `operator`: a C++
# keyword, which rosidl cannot generate.)
string operator_name
# When the override in force expires (node clock); zero when none is.
builtin_interfaces/Time override_expires
# --- Forecast (issue 9) -----------------------------------------------------------------------
# Forecast time until the governing component's amplitude reaches the closure amplitude and the
# comfort model's restriction amplitude, s: 0 when already above, NaN when not approaching (no
# significant growth) or when no component governs.
float64 time_to_closure_s
float64 time_to_comfort_limit_s
# --- Observability (issue 20) -----------------------------------------------------------------
# True while some bridge mode in the estimator band is observed by no healthy sensor (dead,
# stale, stuck, misread or faulty sensors, or a sensor at the mode's node): the data say nothing
# about that mode, so the advisory cannot relax on them. The advisory in force is then held
# (stale_data true: it is not a fresh decision) unless the observed modes restrict more (then
# stale_data is false: a fresh escalation); `reason` starts with "blind to <modes>". A NORMAL is
# never decided while blind, only held from before. With blind_policy speed_limit / closure a
# precautionary restriction follows after blind_after_s.
bool blind
# The unobserved modes: name as in the bridge file and frequency, e.g. "V8 0.328 Hz"; empty when
# not blind.
string[] unobserved_modes
# --- Persistence (issue 20) ---------------------------------------------------------------------
# True when the advisory in force is saved in the node's state_file (a restarted node holds it,
# if it is a restriction); false when no state_file is configured, or when the last write failed
# (disk full, read-only: an ERROR on /diagnostics, retried every state_retry_s) so that a restart
# now would not restore this advisory.
bool state_persisted
