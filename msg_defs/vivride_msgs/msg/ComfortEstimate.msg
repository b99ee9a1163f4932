# Ride comfort of a crossing that starts now, per vehicle type and speed, with every narrow-band
# deck motion at once (issue 21): each sustained one (VIV, or growing) at its amplitude of now,
# the others at their equivalent amplitude over that speed's crossing time; the mean squares add.

std_msgs/Header header
string bridge
# How the comfort values were obtained: "table" (precomputed model) or "simulate" (direct evaluation).
string method
# ISO 8608 road class assumed, "A".."H", or "" for a smooth road.
string road_class
# The governing component (the Advisory's estimate): frequency, Hz, and antinode displacement
# amplitude of now, m (conservative value, i.e. estimate plus its uncertainty margin); NaN and 0
# when none governs.
float64 viv_frequency_hz
float64 viv_amplitude_m
# One entry per (vehicle type, speed).
VehicleComfort[] entries
