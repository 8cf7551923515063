# The sweep bench's runs: four equal, short point sessions (variant a, one
# pass forward at 0.5 progress/s, no dwell, no velocity pass), differing by
# the operator's noise seed only.
#
#   kinrefine sweep models/studies/bench_point_a.yaml --bench --out out/sweep_bench
description: sweep bench, short point a sessions
scenario: point_a
base:
  passes: [[[1.0, 0.5]]]
  velocity_profile: []
  end_dwell_s: 0.0
seeds: 4
timeout_s: 900
metrics: [passes.0.position_rms_m, passes.-1.position_rms_m, simulation.wall_time_s]
success: {metric: passes.-1.position_rms_m, max: 0.006}
