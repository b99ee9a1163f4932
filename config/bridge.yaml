# The default bridge for the comfort model (issue 4): the paper's long suspension bridge.
#
# Choices (documented in vivride_ros/comfort/bridge.py and the README):
# * length_m: 1650 m main span, the span crossed by the vehicle (the paper's road check uses
#   165 s at 10 m/s = 1650 m; Xihoumen-class suspension bridge). Exposure = length / speed.
# * mode shapes: sinusoidal over the span, psi(x) = sin(k pi x / L) with k half-waves,
#   assigned in the usual suspension-bridge order (first antisymmetric, then symmetric, ...).
#   Any mode may instead be given as a table exported from a finite-element model:
#     shape: {x_m: [0, 100, ...], psi: [0.0, 0.31, ...]}   (x strictly increasing, in [0, L])
#   Shapes are normalised to max |psi| = 1 at the antinode.
# * deck_axis_azimuth_deg: bearing of the bridge axis, degrees clockwise from north (the wind's
#   incidence is measured from its normal, 98/278 deg here); optional.
name: paper suspension bridge
length_m: 1650
deck_axis_azimuth_deg: 8.0
speed_min_kmh: 40
speed_max_kmh: 80
modes:
  - {name: V1, frequency_hz: 0.082, half_waves: 2}
  - {name: V2, frequency_hz: 0.103, half_waves: 1}
  - {name: V3, frequency_hz: 0.121, half_waves: 3}
  - {name: V4, frequency_hz: 0.178, half_waves: 4}
  - {name: V5, frequency_hz: 0.197, half_waves: 5}
  - {name: V6, frequency_hz: 0.233, half_waves: 6}
  - {name: V7, frequency_hz: 0.276, half_waves: 7}
  - {name: V8, frequency_hz: 0.328, half_waves: 8}
  - {name: V9, frequency_hz: 0.381, half_waves: 9}
  - {name: V10, frequency_hz: 0.496, half_waves: 11}
  - {name: V11, frequency_hz: 0.557, half_waves: 12}
