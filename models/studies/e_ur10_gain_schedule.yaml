# Study (e), the gain schedule in the ur10-assembly session: the paper's
# wrist button (two K_l and fixed k1, k2) against the schedule estimated
# from the contact's stiffness (gain_schedule: estimated: K_l at half the
# pass map's bound capped at kappa 0.5, k1 and k2 at half the rim loop's
# k1*), with and without a tenfold stiffening of the housing and the part
# at the start of the contact pass (pass 3).  The part on its compliant
# wrist, the scenario's default.  2 x 2 = 4 runs of a whole session.
#
#   kinrefine sweep models/studies/e_ur10_gain_schedule.yaml --out out/study_e
description: >-
  ur10-assembly: the wrist button against the estimated gain schedule,
  with and without a tenfold stiffening at the contact pass
scenario: ur10_assembly
factors:
  gain_schedule: [button, estimated]
  stiffness_jump_factor: [1.0, 10.0]
timeout_s: 3600
metrics:
  - passes.1.position_rms_m
  - passes.-1.position_rms_m
  - passes.-1.max_force_N
  - passes.-1.stability.amplitude_max_N
  - passes.-1.stability.growth
  - final_replay.depth_m
  - final_replay.max_force_N
success: final_replay.success
