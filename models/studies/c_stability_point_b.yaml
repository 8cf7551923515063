# Study (c) on point variant b: the empirical stability of the wrench
# learning loop, kappa x the stiffness of what the wrench sensor feels.
# The point scenario has no wall or contact: the only environment of
# variant b's loop (eq 22, d' from the measured wrench) is the operator's
# hand, a spring of operator.translational_stiffness [N/m] between the
# tool and the intended path, so that key is k_env here (the stability
# analysis, kinrefine stability --variant b, takes the same 800 N/m hand
# as its reference).  K_l is set through kappa (learning_fraction) with the
# hand's stiffness as the reference of wrench_gain (K_l = alpha_z beta_z
# kappa / k_hand), so kappa is already the loop gain normalised by k_env:
# at fixed kappa a stiffer hand only adds the robot's 20000 N/m in series
# (k_eff / k_hand = 1 / (1 + k_hand / k_robot)), and it also guides more
# firmly.  Stable: the session completes with finite metrics and the last
# pass's policy is no worse than the initial one (9.26 mm RMS: a bounded
# error); the table also keeps each pass's RMS and largest error and the
# phase's direction changes, which an oscillating loop drives up.
# 6 x 4 x 2 = 48 runs.
#
#   kinrefine sweep models/studies/c_stability_point_b.yaml --out out/study_c_point_b
description: >-
  point b: wrench-loop stability over kappa 0.05-1 x the operator hand's
  stiffness 200-12800 N/m (the loop's only environment), 2 noise seeds
scenario: point_b
base:
  velocity_profile: []
factors:
  learning_fraction: {logspace: [0.05, 1.0, 6]}
  operator.translational_stiffness: [200.0, 800.0, 3200.0, 12800.0]
seeds: 2
timeout_s: 1800
metrics:
  - passes.1.position_rms_m
  - passes.2.position_rms_m
  - passes.3.position_rms_m
  - passes.-1.position_max_m
  - passes.-1.orientation_rms_rad
  - passes.-1.operator_effort_mean_N
  - passes.-1.direction_changes
  - simulation.realtime_factor
success: {metric: passes.-1.position_rms_m, max: 0.00926}
