# One anemometer at one update of the node (its health is also on /diagnostics as
# vivride/<bridge>/sensor/<id>).

# The anemometer's id (sensors file, `anemometers`).
string id
# Health: OK, WARN (samples cover less than half the window, or input refused since the last
# update) or STALE (no sample for estimator.stale_timeout_s).
string level
# Statistics over the estimator window and over 10 minutes, both ending at the update's time.
WindStats window
WindStats ten_minute
