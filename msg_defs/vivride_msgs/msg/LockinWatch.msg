# A VIV watch: the present deck wind lies in a bridge mode's lock-in window (lockin_file). An
# information, never a restriction: the advisory follows the measured motion alone.

# The mode (index into the bridge file's modes, its name and natural frequency, Hz).
int32 bridge_mode_index
string bridge_mode_name
float64 bridge_mode_frequency_hz
# The window: mean wind-speed band, m/s, and direction sector (from, clockwise from
# sector_start_deg to sector_end_deg), and the events behind a learned window (0: configured).
float64 speed_min_mps
float64 speed_max_mps
float64 sector_start_deg
float64 sector_end_deg
uint32 window_events
# The deck wind over the estimator window that lies in it (while held: the last that did).
float64 speed_mps
float64 direction_deg
float64 turbulence_intensity
# Since when the watch holds; held: the wind left the window less than wind_watch_hold_s ago.
builtin_interfaces/Time since
bool held
# The share of the persistence the classifier needs for this mode under the watch.
float64 persistence_scale
# e.g. "V8 lock-in wind: 7.9 m/s from 278°" (what the dashboard shows).
string text
