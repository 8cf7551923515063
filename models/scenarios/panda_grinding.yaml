# The Panda shoe-grinding transfer of Section IV, experiment 2
# (kinrefine.diagrams.panda_grinding_scenario.PandaGrindingScenario; its field
# documentation and the module's give the reasons for each value).  Copy,
# edit, run:
#
#   kinrefine simulate --scenario my_grinding.yaml --out out/my_grinding
#
# Keys left out keep these defaults; an unknown key, a wrong type or an
# out-of-range value stops the run with a message naming the key.
panda-grinding:
  num_kernels: 30                # N, Gaussian kernels of the CDMP (>= 2)
  # The demonstration on the first shoe: tau and its speed ramps.
  duration_s: 5.0                # [s]
  ramp_fraction: 0.1             # each ramp this fraction of tau, [0, 0.5]
  nominal_force_N: 5.0           # the grinding force (sets the depth) [N]
  band_fraction: 0.5             # success band: nominal +/- this, (0, 1)
  band_progress: [0.1, 0.9]      # [start, end] progress the band applies to
  # The shoe's frame H in the world.
  shoe_position: [0.55, 0.0, 0.05]  # [m]
  shoe_yaw_deg: 90.0             # about the world's z [deg]
  contact_stiffness: 100000.0    # point contact of the shoe [N/m]
  # Operator pass plan: each pass a list of legs [to, speed] or [to, speed,
  # dwell]: the hand goes to progress `to` in [0, 1] at `speed` progress/s
  # (> 0), from progress 0, and presses there for `dwell` s (>= 0).
  passes:
  - [[1.0, 0.15, 3.0], [0.0, 0.15, 3.0]]
  - [[1.0, 0.15, 3.0], [0.0, 0.15, 3.0]]
  # Velocity pass (K_l = 0): [progress, speed] knots of the operator's pace
  # [progress/s]; [] skips the pass.
  velocity_profile: [[0.0, 0.15], [0.5, 0.25], [1.0, 0.15]]
  learning_fraction: 0.15        # kappa, fraction absorbed per update, [0, 1]
  regressor: filtered            # kernel, filtered or augmented
  gamma: 1.0                     # P reset value (> 0)
  fs_min_speed: 0.03             # Frenet-Serret frame holds below this [m/s]
  displacement: d_double_prime   # d (eq 21) or d_double_prime (eq 24)
  # The learner sees the pressing depth (false: the paper's learner).
  pressing_compensation: true
  contact_gate_N: 1.0            # force over which that offset ramps in [N]
  force_limit_N: 60.0            # the replays' force guard [N]
  # The simulated operator's hand (kinrefine.systems.human_operator.OperatorParams).
  operator:
    translational_stiffness: 800.0   # [N/m]
    translational_damping: 15.0      # [N s/m]
    rotational_stiffness: 30.0       # [N m/rad]
    rotational_damping: 0.1          # [N m s/rad]
    force_noise_std: 0.3             # tremor, per axis [N]
    torque_noise_std: 0.015          # [N m]
    noise_bandwidth: 10.0            # [Hz]
    noise_seed: 0
    reaction_delay: 0.15             # [s]
    max_lead: 0.1                    # hand ahead of the robot [progress]
    tolerance: 0.003                 # a leg is reached this close [progress]
    turn_pause: 0.5                  # [s]
    patience: 2.0                    # wait for the robot at a leg's end [s]
    push_gain: 200.0                 # [N per unit progress of lead]
    dwell_push: 5.0                  # press along the path at an end [N]
    correction_time: 0.0             # visual correction T_c [s], 0 = off
    correction_leak_time: 5.0        # [s]
    max_correction_force: 20.0       # [N]
    max_correction_torque: 1.0       # [N m]
    anticipate: true
    # What the operator sees of the intended path
    # (kinrefine.systems.operator_perception.OperatorPerception): the hand
    # pulls toward the intended path moved by a bias and a slowly varying
    # error; 0 and 0: the exact path.
    perception:
      bias_mm: 2.0                   # fixed offset, seeded direction [mm]
      noise_mm: 2.0                  # RMS along the path, per axis [mm]
      correlation: 0.2               # its correlation length [progress]
      seed: 0                        # seed of the bias direction and the noise
      contact: []                    # [start, end] progress where contact guides
      contact_scale: 0.0             # visual error left in contact, [0, 1]
  # Phase controller, eqs (18) and (23)
  # (kinrefine.systems.phase_controller.PhaseControllerParams).
  phase_controller:
    k1: 0.1                          # force gain [1/N]
    k2: 0.2                          # torque gain [1/(N m)]
    force_deadband: 1.0              # [N]
    torque_deadband: 0.1             # [N m]
    k3: 50.0                         # position-displacement gain [1/m]
    k4: 20.0                         # orientation-displacement gain
    position_deadband: 0.002         # [m]
    rotation_deadband: 0.001         # [half rotation vector]
    nu_max: 2.0                      # |nu| limit
    reversal_threshold: 0.05
  max_session_time: 200.0        # simulated time limit of the session [s]
  # The method: kinrefine (these defaults) or paper, the paper's method as
  # written: its preset (the module's PAPER_METHOD) sets each key it names
  # that is left at these defaults (docs/experiments/paper-method.md).
  method: kinrefine
