# A block of consecutive acceleration samples from one deck sensor.
# Data-acquisition systems deliver blocks; one message per sample costs too much at 100 Hz x dozens
# of sensors. sensor_msgs/Imu per sample is accepted as input as well.

# stamp: acquisition time of the FIRST sample in the block.
# frame_id: the sensor id, as listed in the sensors configuration file (sensors.yaml `id`).
std_msgs/Header header

# Sampling rate of the samples in this block, Hz (> 0). Sample k was taken at stamp + k / sample_rate_hz.
float64 sample_rate_hz

# Per-sensor block counter, incremented by one per block; lets the node detect lost or duplicated blocks.
uint32 sequence

# Axis names in the order they appear in `samples`, e.g. ["z"] or ["x", "y", "z"].
# z is vertical (positive up), x along the deck, y across it.
string[] axis_names

# Acceleration in m/s^2, row-major [sample][axis]: len(samples) = n_samples * len(axis_names).
# A constant offset (gravity, sensor bias) is allowed; the estimator removes it.
float64[] samples
