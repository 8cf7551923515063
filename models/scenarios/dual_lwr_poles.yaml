# The bimanual pole assembly of Section IV (ref [16]) on two KUKA LWR 4
# (kinrefine.diagrams.dual_lwr.DualLwrPolesScenario; its field
# documentation and the module's give the reasons for each value).
# Copy, edit, run:
#
#   kinrefine simulate --scenario my_dual_lwr_poles.yaml --out out/my_dual_lwr_poles
#
# Keys left out keep these defaults; an unknown key, a wrong type or an
# out-of-range value stops the run with a message naming the key.
# Generated from the dataclass's defaults (kinrefine.diagrams.
# scenario_comments); edit a copy, not this file.
dual-lwr-poles:
  # The bimanual station
  # (kinrefine.diagrams.dual_lwr_scenario.DualLwrScenario): two KUKA LWR 4
  # arms, pole 1's tip (tool 1) 'gap' before the socket on pole 2 (tool 2),
  # controlled in absolute and relative coordinates.
  station:
    spacing: 1.2                     # between the arms' mounts [m]
    start_position: [0.5, 0.0, 0.5]  # absolute frame at the start, in W [m]
    gap: 0.03                        # pole tip to the socket's mouth [m]
    carry_offset: [0.08, 0.0, -0.12] # the demonstrated carry's move, in W [m]
    carry_yaw_deg: 10.0              # its turn about world z [deg]
    duration: 4.0                    # tau of the carry demonstration [s]
    num_kernels: 20                  # N of both CDMPs (>= 2)
    # Each arm's impedance
    # (kinrefine.systems.free_body_impedance.ImpedanceGains), along t, n, b:
    # equally compliant.
    arm_gains:
      translational: [500.0, 500.0, 500.0] # [N/m], 3 positive
      rotational: [50.0, 50.0, 50.0]     # [N m/rad], 3 positive
    relative_translational_stiffness: 30000.0 # K_r of the relative pose [N/m]
    relative_rotational_stiffness: [1000.0, 1000.0, 20.0] # across, across, about the axis
    time_step: 0.0005                # plant, controllers, CDMPs [s]
    clearance: 0.0005                # socket's radial clearance [m]
    # The station's learner; the session below replaces these three.
    learning_fraction: 0.5           # kappa, [0, 1]
    regressor: filtered              # kernel, filtered or augmented
    gamma: 1.0                       # P reset value (> 0)
    # Phase controller, eq (23)
    # (kinrefine.systems.phase_controller.PhaseControllerParams); the
    # session's nu comes from k3 and k4.
    phase_controller:
      k1: 0.1                            # force gain [1/N]
      k2: 1.0                            # torque gain [1/(N m)]
      force_deadband: 1.0                # [N]
      torque_deadband: 0.1               # [N m]
      k3: 50.0                           # position-displacement gain [1/m]
      k4: 100.0                          # orientation-displacement gain
      position_deadband: 0.002           # [m]
      rotation_deadband: 0.001           # [half rotation vector]
      nu_max: 2.0                        # |nu| limit
      reversal_threshold: 0.05           # a smaller nu against the direction is held at 0
    log_period: 0.001                # of the loggers [s]; null: every time_step
  # The intended absolute path passes an obstacle under the middle of the
  # carry: offset by a C2 bump over progress centre +- width / 2.
  obstacle_offset_m: 0.03        # [m]
  obstacle_centre: 0.5           # [progress]
  obstacle_width: 0.6            # [progress] (> 0)
  held_arm: 1                    # the tool the operator guides: 1 or 2
  # Operator pass plan: each pass a list of legs [to, speed]: the hand goes to
  # progress `to` in [0, 1] at `speed` progress/s (> 0); the first leg starts
  # at progress 0.
  passes:
  - [[1.0, 0.2]]
  - [[0.0, 0.2]]
  - [[1.0, 0.2]]
  # The shortened plan run with quick=True (tests): over the obstacle and
  # back.
  quick_passes:
  - [[0.85, 0.2]]
  - [[0.15, 0.2]]
  # The absolute stack's learner.
  learning_fraction: 1.0         # kappa, fraction absorbed per update, [0, 1]
  regressor: augmented           # kernel, filtered or augmented
  gamma: 3.0                     # P reset value (> 0)
  # The simulated operator's hand
  # (kinrefine.systems.human_operator.OperatorParams), holding tool held_arm.
  operator:
    translational_stiffness: 800.0   # [N/m]
    translational_damping: 15.0      # [N s/m]
    rotational_stiffness: 10.0       # [N m/rad]
    rotational_damping: 0.1          # [N m s/rad]
    force_noise_std: 0.3             # tremor, per axis [N]
    torque_noise_std: 0.015          # [N m]
    noise_bandwidth: 10.0            # [Hz]
    noise_seed: 0                    # seed of the tremor
    reaction_delay: 0.15             # [s]
    max_lead: 0.1                    # hand ahead of the robot [progress]
    tolerance: 0.02                  # a leg is reached this close [progress]
    turn_pause: 0.5                  # [s]
    patience: 1.0                    # wait for the robot at a leg's end [s]
    push_gain: 200.0                 # [N per unit progress of lead]
    dwell_push: 5.0                  # press along the path at an end [N]
    correction_time: 0.0             # visual correction T_c [s], 0 = off
    correction_leak_time: 5.0        # [s]
    max_correction_force: 20.0       # [N]
    max_correction_torque: 1.0       # [N m]
    anticipate: true                 # pull anchored at the robot's progress
    # What the operator sees of the intended path
    # (kinrefine.systems.operator_perception.OperatorPerception): the hand
    # pulls toward the intended path moved by a bias and a slowly varying
    # error; 0 and 0: the exact path.
    perception:
      bias_mm: 2.0                       # fixed offset, seeded direction [mm]
      noise_mm: 2.0                      # RMS along the path, per axis [mm]
      correlation: 0.2                   # its correlation length [progress]
      seed: 0                            # seed of the bias direction and the noise
      contact: []                        # [start, end] progress where contact guides
      contact_scale: 0.0                 # visual error left in contact, [0, 1]
  # The hand pushes along the felt tangent t_p (true) or the intended path's
  # chord (false).
  operator_feels_tangent: true
  max_session_time: 60.0         # simulated limit of the session [s]
  # The insertion after the session (0 skips it): the relative CDMP pushes the
  # pole into the 40 mm socket.
  insertion_depth_m: 0.02        # [m], in [0, 0.04]
  insertion_duration_s: 2.0      # tau of the insertion policy [s]
  insertion_settle_s: 0.5        # simulated after it [s]
  insertion_force_limit_N: 20.0  # success: contact force below this [N]
  # The method: kinrefine (these defaults) or paper, the paper's method as
  # written: its preset (the module's PAPER_METHOD) sets each key it names
  # that is left at these defaults (docs/experiments/paper-method.md).
  method: kinrefine
