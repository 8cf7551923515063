# The Panda peg-in-hole refinement of Section IV, experiment 1
# (kinrefine.diagrams.panda_pih_scenario.PandaPihScenario; its field
# documentation and the module's give the reasons for each value).  Copy,
# edit, run:
#
#   kinrefine simulate --scenario my_pih.yaml --out out/my_pih
#
# Keys left out keep these defaults; an unknown key, a wrong type or an
# out-of-range value stops the run with a message naming the key.
panda-pih:
  num_kernels: 30                # N, Gaussian kernels of the CDMP (>= 2)
  # The displaced grasp: the peg slipped along the flange's x and pivoted
  # about its y (17 mm at the tip).
  grasp_offset_m: 0.01           # [m]
  grasp_rotation_deg: 5.0        # [deg]
  # The hole, below the policy's end pose.
  insertion_depth_m: 0.03        # the policy's tip below the entry [m]
  hole_depth_m: 0.04             # to the bottom [m], > insertion_depth_m
  clearance_m: 0.001             # hole side minus peg side [m]
  chamfer_m: 0.005               # 45 deg entry chamfer, width [m]
  contact_stiffness: 100000.0    # point contact [N/m]
  force_limit_N: 15.0            # the robot stops above this contact force [N]
  depth_tolerance_m: 0.002       # success: depth within this of the insertion [m]
  # The intended path turns from the policy's to the displaced grasp's over
  # this progress.
  blend_start: 0.3
  blend_end: 0.7
  # Operator pass plan: each pass a list of legs [to, speed]: the hand goes
  # to progress `to` in [0, 1] at `speed` progress/s (> 0); the first leg
  # starts where the robot stopped.
  passes:
  - [[0.3, 0.15], [1.0, 0.15]]
  - [[0.3, 0.15], [1.0, 0.15]]
  # [progress, speed] knots of the hand's pace in every guided leg (it
  # slows at the hole); [] keeps the legs' own speeds.
  guide_speed_profile: [[0.75, 0.15], [0.82, 0.05]]
  # Velocity pass (K_l = 0): [progress, speed] knots of the operator's pace
  # [progress/s]; [] skips the pass.
  velocity_profile: [[0.0, 0.15], [0.6, 0.25], [0.8, 0.1], [0.85, 0.04]]
  learning_fraction: 1.0         # kappa, fraction absorbed per update, [0, 1]
  gamma: 3.0                     # P reset value (> 0)
  regressor: augmented           # kernel, filtered or augmented
  end_dwell_s: 0.0               # the operator presses at the ends [s], >= 0
  displacement: d                # d (eq 21) or d_double_prime (eq 24)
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
      contact: [[0.88, 1.0]]         # the hole's walls guide the peg
      contact_scale: 0.0             # visual error left in contact, [0, 1]
  # The hand pushes along the felt tangent t_p (true) or the intended
  # path's chord (false).
  operator_feels_tangent: false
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
