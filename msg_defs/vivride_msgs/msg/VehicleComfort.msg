# Ride comfort of one vehicle type crossing the bridge at one speed (ISO 2631-1).

# Vehicle type name as in vehicles.yaml, e.g. "sedan", "truck" (light truck), "van" (mini van), "bus" (motor bus).
string vehicle
# Crossing speed, km/h.
float64 speed_kmh
# Overall vibration total value, m/s^2 (ISO 2631-1 eq. 9 over the evaluated axes).
float64 ovtv
# Primary ISO 2631-1 comfort reaction label for `ovtv`, e.g. "not uncomfortable".
string comfort_label
# Motion sickness dose value over the crossing, m/s^1.5.
float64 msdv
# Motion sickness incidence, percent of a mixed adult population (= Km * msdv).
float64 msi_percent
# Exposure time = bridge length / speed, s.
float64 exposure_s
