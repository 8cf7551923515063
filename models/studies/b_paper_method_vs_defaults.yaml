# Study (b): the paper's learning law as written against kinrefine's
# defaults, over kappa, on the three point variants of Section III.
# "paper": eq (25) with the kernel vector x(s) of eq (10) as its regressor
# (regressor: kernel) and the pose displacement d of eq (21); "kinrefine":
# each variant's own regressor and displacement (VARIANTS of
# point_refinement: a augmented with d_normal, b filtered with d', c
# filtered with d'').  Five passes (the default three, then back and forth
# once more), no velocity pass: the study is about the learning.  The
# passes needed to reach 90 % (position RMS at or below a tenth of pass 0's
# 9.26 mm; the same policy and target in every run) come from the table's
# metrics.passes.K.position_rms_m; success is reaching it by the last pass.
# The operator knows the intended path (operator.perception 0 mm): the
# perceiving default's 2 mm bias and 2 mm RMS error set a floor of 2-3 mm
# on the error, above the 90 % mark, and the study is about the learning
# law, not the operator.
# 3 x 2 x 5 x 3 = 90 runs.
#
#   kinrefine sweep models/studies/b_paper_method_vs_defaults.yaml --out out/study_b
description: >-
  point a, b, c: eq (25) as written (x(s), d) against kinrefine's defaults,
  kappa 0.1-1, 3 operator noise seeds
scenario: point
base:
  velocity_profile: []
  operator:
    perception: {bias_mm: 0.0, noise_mm: 0.0}
  passes:
    - [[0.6, 0.15], [0.3, 0.15], [1.0, 0.15]]
    - [[0.0, 0.15]]
    - [[1.0, 0.15]]
    - [[0.0, 0.15]]
    - [[1.0, 0.15]]
factors:
  variant: [a, b, c]
  method:
    levels:
      paper: {regressor: kernel, displacement: d}
      kinrefine: {}
  learning_fraction: [0.1, 0.25, 0.5, 0.75, 1.0]
seeds: 3
timeout_s: 1800
metrics:
  - passes.0.position_rms_m
  - passes.1.position_rms_m
  - passes.2.position_rms_m
  - passes.3.position_rms_m
  - passes.4.position_rms_m
  - passes.5.position_rms_m
  - passes.-1.orientation_rms_rad
  - passes.-1.end_position_error_m
  - forward_reverse_consistency.position_max_m
success: {metric: passes.-1.position_rms_m, max: 0.000926}
