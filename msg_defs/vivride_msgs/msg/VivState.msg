# The VIV estimate of one bridge deck: every tracked mode, published after each estimator update.

# stamp: time of the newest sample used.
std_msgs/Header header
# Bridge name from the bridge configuration (one node instance per bridge).
string bridge

# True when at least one mode is in ONSET or LOCKED.
bool is_viv
# Index into `modes` of the governing mode (largest amplitude among ONSET/LOCKED/DECAYING modes,
# else the largest), -1 when no mode is tracked.
int32 dominant_index
# True when the estimate rests on stale data (no fresh samples from enough sensors).
bool stale
# True while some bridge mode in the estimator band is observed by no healthy sensor (issue 20:
# see Advisory.blind); the estimate then says nothing about the modes of `unobserved_modes`.
bool blind
# The unobserved modes ("V8 0.328 Hz": bridge-file name and frequency), and for each, in the same
# order, the ids of the configured sensors that would restore it (each observes it above
# estimator.observability_min of its antinode when healthy), comma-separated; an empty entry: no
# configured sensor observes it (a layout fault). /diagnostics says why each sensor is out.
string[] unobserved_modes
string[] restoring_sensors

# Tracked modes.
VivMode[] modes

# Length of the analysis window, s, and number of sensors that delivered fresh data.
float64 window_s
uint32 sensors_ok

# --- Wind (issue 25): empty/NaN for a node without anemometers -----------------------------------
# The deck wind over the estimator window ending at wind_time (valid false without anemometers).
WindStats wind
# The end of the wind's statistics: the full update that last computed them (the wind branch
# runs every wind_update_period_s; between, its last report is carried); zero without
# anemometers.
builtin_interfaces/Time wind_time
# The VIV watches in force (the deck wind in a mode's lock-in window; information only).
LockinWatch[] watches
# The mean wind over each VIV event in progress (beside its VivMode, by track_id).
EventWind[] event_winds
