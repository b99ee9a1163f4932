# Ride-comfort estimate for the current VIV estimate, per vehicle type and speed.

std_msgs/Header header
string bridge
# How the comfort values were obtained: "table" (precomputed model) or "simulate" (direct evaluation).
string method
# ISO 8608 road class assumed, "A".."H", or "" for a smooth road.
string road_class
# The VIV input used: frequency, Hz, and antinode displacement amplitude, m (conservative value,
# i.e. estimate plus its uncertainty margin).
float64 viv_frequency_hz
float64 viv_amplitude_m
# One entry per (vehicle type, speed).
VehicleComfort[] entries
