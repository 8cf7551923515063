# The actuator assembly of Section IV, experiment 3, on a UR10
# (kinrefine.diagrams.ur10_scenario.Ur10AssemblyScenario; its field
# documentation and the module's give the reasons for each value).
# Copy, edit, run:
#
#   kinrefine simulate --scenario my_ur10_assembly.yaml --out out/my_ur10_assembly
#
# Keys left out keep these defaults; an unknown key, a wrong type or an
# out-of-range value stops the run with a message naming the key.
# Generated from the dataclass's defaults (kinrefine.diagrams.
# scenario_comments); edit a copy, not this file.
ur10-assembly:
  num_kernels: 30                # N, Gaussian kernels of the CDMP (>= 2)
  demonstration_duration_s: 5.0  # tau of the taught policy [s]
  # The bore's entry H0 where the policy was taught, and the housing's
  # displacement from it (the policy fails there).
  entry_position_m: [0.7, 0.16, 0.3] # [x, y, z] in W [m]
  housing_offset_m: [0.003, -0.002, 0.0] # [x, y, z] [m]
  housing_tilt_deg: 0.0          # about world x at the entry [deg]
  insertion_depth_m: 0.03        # the policy's depth of E below the entry [m]
  bore_depth_m: 0.05             # > insertion_depth_m [m]
  clearance_m: 0.0003            # bore radius minus part radius [m]
  part_length_m: 0.08            # the actuator part [m]
  part_chamfer_m: 0.002          # 45 deg chamfer of its tip [m], 0: none
  # The part hangs from the gripper on a remote-centre-compliance device, its
  # centre at the part's tip (the module docstring's "The compliant wrist");
  # false: the part is rigid on the peg.
  compliant_wrist: true
  part_mass_kg: 0.2              # the part below the device [kg]
  wrist_lateral_stiffness: 5000.0 # along the tool's x, y at the centre [N/m]
  wrist_rotational_stiffness: 50.0 # about x, y at the centre [N m/rad]
  wrist_lateral_damping: 20.0    # [N s/m]
  wrist_rotational_damping: 0.1  # [N m s/rad]
  contact_stiffness: 100000.0    # part and housing, point contact [N/m]
  force_limit_N: 30.0            # the guard of autonomous execution [N]
  depth_tolerance_m: 0.001       # success: depth within this of the insertion [m]
  # The intended path turns from the policy's to the displaced housing's over
  # this progress.
  blend_start: 0.3
  blend_end: 0.7
  # Operator pass plan: each pass a list of legs [to, speed] or [to, speed,
  # dwell]: the hand goes to progress `to` in [0, 1] at `speed` progress/s (>
  # 0) and presses `dwell` s (>= 0) there; the first leg starts where the
  # robot stopped.
  passes:
  - [[0.7, 0.15], [0.8, 0.1], [0.875, 0.04]]
  - [[0.7, 0.15], [0.8, 0.1], [0.875, 0.04]]
  - [[0.7, 0.15], [0.85, 0.1], [0.95, 0.03], [0.78, 0.1], [0.95, 0.03], [0.78, 0.1], [0.95, 0.03], [0.78, 0.1], [0.95, 0.03], [0.78, 0.1], [0.98, 0.02], [0.8, 0.1]]
  # kappa of K_l (d', eq 22) in contact, against the contact's stiffness in
  # series with the compliant wrist's and the arm's; kappa while the wrist
  # button is pressed, against the hand's stiffness; the button is released
  # beyond button_release_progress.
  learning_fraction: 0.05        # [0, 1]
  free_space_learning_fraction: 0.5 # [0, 1]
  button_release_progress: 0.87  # [progress]
  free_gain_follows_nu: true     # K_l times min(|nu|, 1) in free space
  contact_gain_follows_nu: false # likewise beyond the release
  contact_learns_orientation: true # learn d' rotation beyond the release too
  gain_period_s: 0.01            # how often the session sets K_l [s]
  # button: the two K_l above and fixed k1, k2 (the paper's wrist button);
  # estimated: K_l and k1, k2 from the contact's estimated stiffness
  # (kinrefine.diagrams.ur10_gain_schedule).
  gain_schedule: button
  schedule_margin: 0.5           # K_l / K_l* and k1 / k1* when estimated, (0, 1)
  stiffness_jump_factor: 1.0     # housing and part stiffen by this, 1: never
  stiffness_jump_pass: 3         # at the start of this guided pass (>= 1)
  # The simulated operator's hand
  # (kinrefine.systems.human_operator.OperatorParams).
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
    tolerance: 0.003                 # a leg is reached this close [progress]
    turn_pause: 0.5                  # [s]
    patience: 2.0                    # wait for the robot at a leg's end [s]
    push_gain: 250.0                 # [N per unit progress of lead]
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
      contact: [[0.87, 1.0]]             # [start, end] progress where contact guides
      contact_scale: 0.0                 # visual error left in contact, [0, 1]
  # Phase controller, eq (18), from the wrist sensor
  # (kinrefine.systems.phase_controller.PhaseControllerParams).
  phase_controller:
    k1: 0.03                         # force gain [1/N]
    k2: 0.2                          # torque gain [1/(N m)]
    force_deadband: 1.0              # [N]
    torque_deadband: 0.1             # [N m]
    k3: 50.0                         # position-displacement gain [1/m]
    k4: 100.0                        # orientation-displacement gain
    position_deadband: 0.002         # [m]
    rotation_deadband: 0.001         # [half rotation vector]
    nu_max: 2.0                      # |nu| limit
    reversal_threshold: 0.5          # a smaller nu against the direction is held at 0
  max_session_time: 130.0        # simulated limit of the guided session [s]
  # The method: kinrefine (these defaults) or paper, the paper's method as
  # written: its preset (the module's PAPER_METHOD) sets each key it names
  # that is left at these defaults (docs/experiments/paper-method.md).
  method: kinrefine
