# Refinement of the bundled peg-in-hole approach on a compliant tool without
# a robot arm (kinrefine.diagrams.point_scenario.PointScenario; the field
# documentation there gives the reasons for each value).  Copy, edit, run:
#
#   kinrefine simulate --scenario my_point.yaml --out out/my_point
#
# Keys left out keep these defaults; an unknown key, a wrong type or an
# out-of-range value stops the run with a message naming the key.
point:
  # Variant of Section III: c = compliant in all directions, no sensor, d''
  # of eq (24), nu from the displacement (eq 23), as the paper's KUKA LWR 4.
  variant: c
  num_kernels: 30                # N, Gaussian kernels of the CDMP (>= 2)
  # The operator's intended path: the policy displaced over its middle
  # (normal to the path, and rotated) and at its end (horizontally).
  offset_middle_m: 0.02          # [m]
  offset_middle_deg: 10.0        # [deg]
  offset_end_m: 0.01             # [m]
  # Operator pass plan: each pass a list of legs [to, speed]: the hand goes
  # to progress `to` in [0, 1] at `speed` progress/s (> 0); a pass ends at
  # an end of the path.  Pass 1 turns twice on the way (0.6 -> 0.3 -> 1.0).
  passes:
  - [[0.6, 0.15], [0.3, 0.15], [1.0, 0.15]]
  - [[0.0, 0.15]]
  - [[1.0, 0.15]]
  # Velocity pass (K_l = 0, stiff normal plane): [progress, speed] knots of
  # the operator's pace [progress/s]; [] skips the pass.
  velocity_profile: [[0.0, 0.1], [0.5, 0.25], [1.0, 0.1]]
  # The learner (null keeps the variant's, the values shown here):
  # regressor kernel (eq 25 as written), filtered, or augmented (filtered
  # with the augmented error; not with d_prime).
  regressor: filtered
  learning_fraction: 0.5         # kappa, fraction absorbed per update, [0, 1]
  gamma: 1.0                     # P reset value (> 0)
  forgetting: 1.0                # lambda, in (0, 1]
  end_dwell_s: 3.0               # the operator presses at each end before turning [s]
  # Displacement override: d, d_prime, d_double_prime (eqs 21, 22, 24) or
  # d_normal (eq 21 with its position part normal to t_p); null keeps the
  # variant's (a: d_normal, b: d_prime, c: d_double_prime).
  displacement: null
  # Frenet-Serret stiffness along (t, n, b); null keeps the variant's
  # (c: [500, 500, 500] N/m and [50, 50, 50] N m/rad).
  translational_stiffness: null  # [N/m]
  rotational_stiffness: null     # [N m/rad]
  tool_mass_kg: 3.0              # the end effector's apparent mass [kg]
  tool_rotational_inertia_kg_m2: 0.05  # isotropic [kg m^2]
  # The operator pushes along the robot's felt tangent t_p (true) or along
  # the intended path's chord (false); null keeps the variant's
  # (a, c: true; b: false).
  operator_feels_tangent: true
  # The simulated operator's hand (kinrefine.systems.human_operator.OperatorParams).
  operator:
    translational_stiffness: 800.0   # [N/m]
    translational_damping: 15.0      # [N s/m]
    rotational_stiffness: 10.0       # [N m/rad]
    rotational_damping: 0.1          # [N m s/rad]
    force_noise_std: 0.3             # tremor, per axis [N]
    torque_noise_std: 0.015          # [N m]
    noise_bandwidth: 10.0            # [Hz]
    noise_seed: 0
    reaction_delay: 0.15             # [s]
    max_lead: 0.1                    # hand ahead of the robot [progress]
    tolerance: 0.003                 # a leg is reached this close [progress]
    turn_pause: 0.5                  # [s]
    patience: 4.0                    # wait for the robot at a leg's end [s]
    push_gain: 200.0                 # [N per unit progress of lead]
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
  # The method: kinrefine (these defaults) or paper, the paper's method as
  # written: its preset (the module's PAPER_METHOD) sets each key it names
  # that is left at these defaults (docs/experiments/paper-method.md).
  method: kinrefine
