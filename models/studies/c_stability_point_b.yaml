# Study (c) on point variant b: the empirical stability boundary K_l x k_env
# that the stability analysis (kinrefine stability --variant b) predicts.
# NOT RUNNABLE YET: the point scenario has no environment, so this spec is
# written against the key it will need, `environment_stiffness` (a wall
# along the path's normal that the tool presses, [N/m]), and is refused
# ("unknown key point.environment_stiffness") until the scenario has it;
# the tests check exactly that.  K_l is set through kappa
# (learning_fraction).  Stable: the session completes with finite metrics
# and the force displacement's oscillation does not grow; until the
# scenario reports that, success is a bounded last-pass error.
# 6 x 7 x 2 = 84 runs.
#
#   kinrefine sweep models/studies/c_stability_point_b.yaml --out out/study_c_point_b
description: >-
  point b: stability over kappa 0.05-1 x environment stiffness 1e2-1e6 N/m
  (needs the scenario key environment_stiffness)
scenario: point_b
base:
  velocity_profile: []
factors:
  learning_fraction: {logspace: [0.05, 1.0, 6]}
  environment_stiffness: {logspace: [1.0e2, 1.0e6, 7]}
seeds: 2
timeout_s: 1800
metrics:
  - passes.-1.position_rms_m
  - passes.-1.operator_effort_mean_N
success: {metric: passes.-1.position_rms_m, max: 0.01}
