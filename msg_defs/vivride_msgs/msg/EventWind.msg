# The mean deck wind over a VIV event so far: a tracked mode out of QUIET (VivMode.track_id),
# averaged over the full updates since its event started (the estimator-window winds).

uint32 track_id
int32 bridge_mode_index
builtin_interfaces/Time event_start
WindStats wind
