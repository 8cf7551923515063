# Study (d): how the refinement degrades with the operator's precision.
# The simulated operator pulls the tool toward the intended path as they
# see it (systems/operator_perception.py): a bias fixed for the session
# along a seeded direction and a slowly varying error along progress
# (correlation 0.2), both in millimetres.  Visual localisation of the hand
# at arm's length is precise to millimetres (van Beers, Sittig and Denier
# van der Gon 1999, J. Neurophysiol. 81(3)); the default operator has 2 mm
# of each.  Here bias and noise are scaled together, 0 (the operator who
# knows the path), 1, 2 (the default) and 4 mm, over 3 perception seeds
# (at 0 mm the seeds are the same session).  Point a has no contact, so
# the visual error acts along the whole path.  Success: the three passes
# halve the policy's initial position error (9.26 mm RMS to the intended
# path), i.e. the final RMS is at most 4.63 mm.  4 x 3 = 12 runs.
#
#   kinrefine sweep models/studies/d_operator_perception.yaml --out out/study_d_perception
description: >-
  point a: refinement against the operator's perceived-path error, bias and
  noise 0-4 mm, 3 perception seeds
scenario: point_a
base:
  velocity_profile: []
factors:
  precision:
    levels:
      "0 mm": {operator.perception.bias_mm: 0.0, operator.perception.noise_mm: 0.0}
      "1 mm": {operator.perception.bias_mm: 1.0, operator.perception.noise_mm: 1.0}
      "2 mm": {operator.perception.bias_mm: 2.0, operator.perception.noise_mm: 2.0}
      "4 mm": {operator.perception.bias_mm: 4.0, operator.perception.noise_mm: 4.0}
seeds: 3
seed_key: operator.perception.seed
timeout_s: 1800
metrics:
  - passes.1.position_rms_m
  - passes.2.position_rms_m
  - passes.3.position_rms_m
  - passes.-1.orientation_rms_rad
  - passes.-1.end_position_error_m
success: {metric: passes.-1.position_rms_m, max: 0.00463}
