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

# Tracked modes.
VivMode[] modes

# Length of the analysis window, s, and number of sensors that delivered fresh data.
float64 window_s
uint32 sensors_ok

# --- Wind (issue 25): empty/NaN for a node without anemometers -----------------------------------
# The deck wind over the estimator window at this update (valid false without anemometers).
WindStats wind
# The VIV watches in force (the deck wind in a mode's lock-in window; information only).
LockinWatch[] watches
# The mean wind over each VIV event in progress (beside its VivMode, by track_id).
EventWind[] event_winds
