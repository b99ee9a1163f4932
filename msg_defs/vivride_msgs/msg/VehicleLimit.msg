# The allowed speed band of one vehicle type.

string vehicle
# False when no speed in the posted range satisfies the comfort limits for this vehicle type.
bool allowed
# Allowed speed band, km/h (NaN when not allowed).
float64 min_speed_kmh
float64 max_speed_kmh
