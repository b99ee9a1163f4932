# Wind statistics over one averaging time: of one anemometer, or of the deck (the mean of its
# healthy anemometers). README "Wind": the conventions. NaN where undefined (no samples, calm
# below 0.5 m/s, no deck axis in the bridge file).

# Averaging time, s (600: the 10-minute convention; or the estimator window, 90 by default).
float64 averaging_s
# Samples used, and the share of the averaging time they cover (0..1).
uint32 samples
float64 coverage
# True when the samples cover at least half the averaging time and a mean speed exists.
bool valid
# Mean wind speed U, m/s: the magnitude of the mean horizontal velocity (the mean of the
# along-wind component).
float64 speed_mps
# Mean wind direction, deg: where the wind comes from, clockwise from north, [0, 360).
float64 direction_deg
# Incidence relative to the deck normal, deg in [-90, 90): 0 = the wind blows square across the
# deck (from either side), +-90 = along it, positive = clockwise of the normal.
float64 incidence_deg
# Turbulence intensity sigma_u / U (sigma_u: standard deviation of the along-wind component).
float64 turbulence_intensity
# sigma_u, m/s.
float64 speed_std_mps
# Vertical angle of attack of the mean wind, deg, positive when the air rises.
float64 attack_deg
