# Study (d): operator precision.  The operator perceives the intended path
# with a constant bias and a noise (a person positions a hand to within a
# few millimetres); the study shows how the refined policy degrades with
# them.  NOT RUNNABLE YET: the operator has no perceived-path error, so the
# spec is written against the keys it will need,
# `operator.perceived_path_bias_m` (a constant offset of the perceived path,
# normal to it [m]) and `operator.perceived_path_noise_m` (the standard
# deviation of a slowly varying perception error [m], drawn from the
# operator's noise seed), and is refused ("unknown key
# point.operator.perceived_path_bias_m") until the operator has them; the
# tests check exactly that.  The session that adds the keys cites the
# source of the ranges (0-5 mm here, the issue's "a few millimetres").
# 4 x 4 x 5 = 80 runs.
#
#   kinrefine sweep models/studies/d_operator_precision.yaml --out out/study_d
description: >-
  point a: refinement against the operator's perceived-path bias 0-5 mm x
  noise 0-5 mm, 5 operator noise seeds (needs the operator keys
  perceived_path_bias_m, perceived_path_noise_m)
scenario: point_a
base:
  velocity_profile: []
factors:
  operator.perceived_path_bias_m: [0.0, 0.001, 0.002, 0.005]
  operator.perceived_path_noise_m: [0.0, 0.001, 0.002, 0.005]
seeds: 5
timeout_s: 1800
metrics:
  - passes.-1.position_rms_m
  - passes.-1.orientation_rms_rad
  - passes.-1.end_position_error_m
success: {metric: passes.-1.position_rms_m, max: 0.002}
