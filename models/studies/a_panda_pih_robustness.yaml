# Study (a): how robust the panda-pih refinement is to the grasp error.
# The peg slips along the flange's x (grasp_offset_m) and pivots about its y
# (grasp_rotation_deg); the operator's tremor differs by seed.  Success: the
# refined policy's autonomous replay inserts the peg (final_replay.success).
# 4 x 5 x 5 = 100 runs of a whole session (minutes each): for a cluster or
# a night, not a shared laptop.
#
#   kinrefine sweep models/studies/a_panda_pih_robustness.yaml --out out/study_a
description: >-
  panda-pih: success rate over grasp offsets 0-15 mm x rotations 0-8 deg x
  5 operator noise seeds
scenario: panda_pih
factors:
  grasp_offset_m: {linspace: [0.0, 0.015, 4]}      # 0, 5, 10, 15 mm
  grasp_rotation_deg: {linspace: [0.0, 8.0, 5]}    # 0, 2, 4, 6, 8 deg
seeds: 5                   # operator.noise_seed 0-4
timeout_s: 3600
metrics:
  - final_replay.depth_m
  - final_replay.max_force_N
  - final_replay.lateral_offset_m
  - initial_attempt.stop_progress
  - passes.-1.position_rms_m
  - simulation.realtime_factor
success: final_replay.success
