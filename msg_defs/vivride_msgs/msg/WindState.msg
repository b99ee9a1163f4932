# The wind on a bridge deck, published on vivride/wind after every full update of a node with
# anemometers (sensors file, `anemometers`).

# stamp: the end of the statistics (the full update that computed them: every
# wind_update_period_s; a report carried between keeps its stamp).
std_msgs/Header header
string bridge

# Every anemometer's statistics and health.
AnemometerWind[] anemometers
# The deck wind (the mean of the anemometers that are not STALE) over the estimator window and
# over 10 minutes.
WindStats deck
WindStats deck_ten_minute
# The VIV watches in force (one per mode whose lock-in window holds the deck wind).
LockinWatch[] watches
# The classifier's persistence scale for every mode without a watch: 1, or
# more at high turbulence outside every lock-in window (that storm prior is off in the node).
float64 persistence_scale
# The mean wind over each VIV event in progress.
EventWind[] event_winds
