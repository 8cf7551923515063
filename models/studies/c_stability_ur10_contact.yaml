# Study (c), on the ur10-assembly station's contact: the empirical
# stability boundary of the learning loop in contact, K_l x k_env.  The
# contact K_l is set through its kappa (learning_fraction: wrench_gain
# against the contact stiffness the station computes), k_env is the point
# contact stiffness of the part and the housing.  Stable: no growing
# oscillation of the contact force in the last guided pass
# (contact_oscillation: amplitude below 2 N, growth <= 1).
# 5 x 5 x 2 = 50 runs of a whole session.
#
#   kinrefine sweep models/studies/c_stability_ur10_contact.yaml --out out/study_c_ur10
description: >-
  ur10-assembly: contact stability over kappa 0.02-0.5 x contact stiffness
  1e4-1e6 N/m, 2 operator noise seeds
scenario: ur10_assembly
factors:
  learning_fraction: {logspace: [0.02, 0.5, 5]}
  contact_stiffness: {logspace: [1.0e4, 1.0e6, 5]}
seeds: 2
timeout_s: 3600
metrics:
  - passes.-1.stability.amplitude_max_N
  - passes.-1.stability.growth
  - final_replay.depth_m
  - final_replay.max_force_N
  - contact_stiffness_N_per_m
success: passes.-1.stability.stable
