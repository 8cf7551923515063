# Study (d): how the refinement degrades with the operator's imprecision,
# of one kind: the hand's tremor.  The perceived-path error, the other
# kind, is its own study (d_operator_perception.yaml); this one keeps the
# operator who knows the path (operator.perception 0 mm) so that the
# tremor is the only imprecision.  The tremor (OperatorParams:
# force_noise_std 0.3 N, torque_noise_std 0.015 N m at 10 Hz, the torque
# the force at a 5 cm lever): scaled together 0, 1, 2 and 4 times the
# default.  Statically, 0.3 N moves the tool by 0.23 mm against variant
# a's 500 N/m normal plane and the 800 N/m hand in parallel (less at
# 10 Hz); at 4 x, 1.2 N exceeds
# the phase controller's 1 N force deadband.  Monte Carlo over the
# tremor's seed (at 0 x the five seeds are the same session).
# 4 x 5 = 20 runs.
#
#   kinrefine sweep models/studies/d_operator_noise.yaml --out out/study_d
description: >-
  point a: refinement against the operator's tremor, 0-4 x the default
  (0.3 N, 0.015 N m), 5 noise seeds
scenario: point_a
base:
  velocity_profile: []
  operator:
    perception: {bias_mm: 0.0, noise_mm: 0.0}
factors:
  tremor:
    levels:
      "0x": {operator.force_noise_std: 0.0, operator.torque_noise_std: 0.0}
      "1x": {operator.force_noise_std: 0.3, operator.torque_noise_std: 0.015}
      "2x": {operator.force_noise_std: 0.6, operator.torque_noise_std: 0.03}
      "4x": {operator.force_noise_std: 1.2, operator.torque_noise_std: 0.06}
seeds: 5
timeout_s: 1800
metrics:
  - passes.1.position_rms_m
  - passes.2.position_rms_m
  - passes.3.position_rms_m
  - passes.-1.orientation_rms_rad
  - passes.-1.end_position_error_m
  - passes.-1.direction_changes
success: {metric: passes.-1.position_rms_m, max: 0.002}
