"""The UR10 actuator assembly (Section IV, experiment 3): ``ur10-assembly``.

STATUS: the success metric is met on defaults (``final_replay.success``:
replay depth 29.8 mm of 30 +- 1, peak contact 18.2 N under the 30 N
guard, contact stable), with the part on a compliant wrist (a
remote-centre-compliance device, "The compliant wrist" below) and the
contact kappa at 0.05 (the pass plan unchanged); the entry pass leaves
the entry 0.33 mm off the bore's axis.  The bore below progress 0.9
(15-30 mm deep) stays ~3 mm off: the device takes it with ~15 N of wall
force ("Findings", "With the compliant wrist").  Without the device
(``compliant_wrist`` off) it is not met: the guided passes teach the
entry (0.18 mm) but the bore below it stays 0.9-3.5 mm off and the stiff
arm jams the part there (replay 11.5 mm deep, 33.6 N; "Findings",
"Rigid part", "Bore passes").

The station (:func:`make_ur10_station`): a MultibodyPlant (1 ms) and
SceneGraph with the UR10 (:func:`~kinrefine.models.ur10.add_ur10`) under
:func:`~kinrefine.systems.stiff_arm.make_stiff_arm` (differential IK at E,
InverseDynamicsController at 20 Hz, drive inertia, gravity-compensated
wrist F/T sensor), the ``peg`` tool as the gripper whose mass and inertia
the controller knows, the actuator part below it on a compliant wrist
(:func:`add_compliant_part`; rigid on the peg's body with
``compliant_wrist`` off, :func:`add_actuator_part`), the displaced housing
(:func:`~kinrefine.models.environments.add_actuator_housing`), the
:class:`~kinrefine.systems.refinement_stack.RefinementStack` in variant (b)
(nu from the wrench, eq 18; d' of eq 22), the
:class:`~kinrefine.systems.human_operator.HumanOperator` whose wrench acts
on the peg's body at E (above the device: the hand holds the tool, the
sensor reads the push), and the
:class:`~kinrefine.systems.autonomous_drive.AutonomousDrive` with the force
guard for autonomous execution.

Decisions:

* **The compliant wrist** (``compliant_wrist``, on): industrial
  peg-in-hole with stiff position-controlled arms puts a passive
  remote-centre-compliance (RCC) device between the flange (here: the F/T
  sensor) and the gripper: laterally soft, axially stiff, turning about a
  centre near the part's tip, so that a lateral force at the tip
  translates the part and a moment about the tip turns it (Whitney,
  "Quasi-static assembly of compliantly supported rigid parts", ASME J.
  Dyn. Syst. Meas. Control 104(1), 65-77, 1982; Watson's RCC patent, US
  4,098,001, 1978; products: ATI Industrial Automation's compensators,
  "Compensator 9116 Series 000, 100, and 200 and 9115 Series 400
  Installation and Operation Manual", doc. 9610-15-1000-04, 2005).  The
  paper's "stiff in all directions" is the robot; such a device is part of
  the tool.  Model (:func:`add_compliant_part`): the part is its own body
  under the peg's (which now stands for the sensor-side plate and the
  gripper), joined by prismatic x, prismatic y, revolute x, revolute y at
  the compliance centre (E, the part's tip), each with a spring and a
  damper (PrismaticSpring / RevoluteSpring, joint damping); axial and
  torsional directions rigid (an RCC's axial stiffness is orders above
  its lateral one).  Values: lateral ``wrist_lateral_stiffness`` = 5e3
  N/m, in the 1e3-1e4 N/m of such devices (exact catalogue figures of a
  model were not at hand: take the chosen device's datasheet values when
  known); rotational 50 N m/rad, i.e. k_theta / k_x = (0.1 m)^2, the
  ratio of a device whose elastic elements sit ~0.1 m above the centre
  (Whitney's l^2 = k_theta / k_x), as for a part held 80 mm below the
  gripper; damping 20 N s/m and 0.1 N m s/rad, damping ratio ~0.3 of the
  25 Hz lateral and 53 Hz rotational modes with the 0.2 kg part
  (``part_mass_kg``; elastomer pads damp less, ~0.05-0.15: a choice
  for a quiet simulation, not a datasheet value).  Both modes are far
  below the 1 ms step's limit (explicit springs, implicit joint damping).
  No travel stop is modelled: the largest deflection measured on
  defaults is 3.1 mm (replay), which the chosen device's travel must
  cover; RCC devices are commonly quoted with a lateral travel of about
  +-2.5 mm, so this housing offset (3.6 mm) is at or beyond the travel
  of many (a device with more travel, or a smaller offset).  The hand
  acts on the peg's body at E, above the device (it holds the tool, not
  the part); the sensor, above the device too, reads
  the wall force through its springs.  The controller's model (the stiff
  arm rebuilds the tool by kind) is the peg only, so it lacks the part's
  0.2 kg at E: ~2 N of gravity it does not feed forward, a static sag of
  2 N / 1.5e5 N/m = 13 um.  The sensor's load compensation takes the
  whole payload (:func:`sensor_tool`: peg plus part at zero deflection,
  as a real cell identifies the payload under its sensor); measured at
  the start pose |f| < 0.04 N, during the free approach |f| <= 0.7 N
  (the part's inertia on its springs; the phase controller's deadband
  is 1 N).  The part is kept off the peg's box and the arm's links
  (bodies joined through the device's links are not adjacent, so
  SceneGraph would let them collide); the peg's box stays excluded from
  the housing (:func:`peg_geometries`), the part is not.
* **The part.**  tools.py has no cylindrical part and the stiff arm's
  controller plant rebuilds the tool by kind, so the part is a geometry
  (a chamfered prism, below; a Cylinder with ``part_chamfer_m`` = 0) of
  radius :data:`~kinrefine.models.environments.ACTUATOR_RADIUS` (length 80 mm),
  its end face at E: on its own body under the compliant wrist (above),
  or, with ``compliant_wrist`` off, registered on the peg's body with the
  peg's box excluded from collisions with the housing: the controller's
  model and the sensor's load compensation then stay exact (the 0.19 kg
  of the peg stand for the part's mass).
* **Variant (b)'s F_T** is the sensor's reading moved to E
  (:class:`~kinrefine.systems.tcp_signals.SensorWrenchAtTcp`): hand plus
  contact, as on the real cell; the drive adds its virtual push to it.
* **The policy**: the bundled approach
  (:func:`~kinrefine.models.demonstrations.peg_in_hole_approach`) shifted
  so that it ends ``insertion_depth_m`` below the nominal entry H0 in the
  UR10's workspace.  The housing is displaced by ``housing_offset_m``
  (3 mm, -2 mm: 3.6 mm, twelve times the 0.3 mm clearance), so the part
  lands on the rim.
* **The part's chamfer** (``part_chamfer_m``, 2 mm at 45 degrees): the
  part is a 48-sided convex prism (vertices on the radius) whose tip edge
  is chamfered, as the lead-in of a real actuator tube.  It catches a
  lateral error up to chamfer + clearance = 2.3 mm; the housing's 3.6 mm
  offset stays beyond it, so the attempt still lands flat on the rim
  (stop at progress 0.877, 0.9 mm above the entry, as without it).
* **The operator's button** (Section IV: K_l, k1, k2 set by a button at
  the wrist) and the gain schedule (:func:`scheduled_gain`, set every
  ``gain_period_s`` = 10 ms by the session loop): below
  ``button_release_progress`` (0.87, 4 mm above the entry) the free-space
  K_l, kappa ``free_space_learning_fraction`` = 0.5 against the hand's
  800 N/m, times min(|nu|, 1); beyond it the contact K_l, kappa
  ``learning_fraction`` = 0.05 against the contact's effective stiffness
  (:func:`effective_contact_stiffness`: the wall in series with the
  compliant wrist and the arm, 4.4e3 N/m; 3.8e4 N/m without the device).
  With the device the same kappa means a K_l 8.6 times larger than on
  the rigid part, and the contact learning overshoots: it credits the
  wall force to the kernels that set the pose up to ~0.08 earlier in
  progress, where no contact is measured any more, so the entry (0.85-0.9)
  is corrected past the bore's axis (signed errors in "Findings", "With
  the compliant wrist").  Measured on the default plan, entry error
  (progress 0.88) after the entry pass and the replay's peak: kappa 1.0:
  1.57 mm, tripped at 43 N; 0.2: 1.63 mm (overshot), 19.3 N; 0.1: 0.90 mm,
  22.0 N; 0.05: 0.33 mm, 18.2 N; 0.025: 0.13 mm (0.9: 0.78 mm), 18.7 N;
  all four inserted 29.8 mm.  At 0.05 the force part of K_l is half
  the rigid defaults' (kappa / k: 0.05 / 4.4e3 N/m against 1.0 / 3.8e4
  N/m).  Rigid, kappa 1.0 was taken rather than 0.3: the chamfer's
  lateral push is learned only while the phase moves onto it,
  a few hundred ticks per approach, and at 0.3 the entry error fell by
  ~0.87 per approach (below); measured at 1.0, 4 approaches took it 2.02
  -> 0.18-0.34 mm, the contact stable.  Why |nu|: the
  stability analysis (:mod:`~kinrefine.systems.gain_scheduler`, closed
  form (d)) puts the critical K_l nearly proportional to |nu|; at turns nu
  passes through 0 while the RLS gain is high (P is reset at every sign
  change).  Its worst case (rho at a reset) gives kappa* = 0.012 at 800
  N/m and nu = 0.5 and 0.015 at 3.8e4 N/m; the real stack learns stably
  far above that (rho falls as 1 / samples within a kernel's visit), so
  the worst case with a margin would not learn at all: measured, the
  free-space gain kappa = 0.5 x |nu| learns 3.6 -> 0.12 mm at progress
  0.8 in two passes, monotonically.
* **Phase gains**: k1 = 0.03 /N (a third of the default) and
  ``reversal_threshold`` 0.5 (the default 0.05, previously 0.2): a reversal
  needs a net push of 17.7 N against the running direction.  The contact's
  upward push must then exceed the operator's push by that much to turn
  the CDMP, which it does not on the rim: no chatter, no resynchronisation
  (measured before the fix of "Findings": 28.4 N steady for 40 s on the
  rim, 0 reversals; with 0.2, 75 reversals a second).  The price: the
  operator reverses only with a lead above ~0.09 (push_gain 200 N per
  unit progress), so every turn of the plan is at least 0.1 in progress
  away from where the robot is; and on the chamfer the push and the
  contact balance anywhere in that 17.7 N band with nu = 0.
* **The pass plan** (``passes``; (to, speed) or (to, speed, dwell)):
  two passes over the hover and the descent above the housing, back to
  0.7 and down to 0.875 (2 mm above the entry), the last leg slow (0.04
  /s) so the robot arrives without overshooting into the rim; then the
  entry pass: an operator who feels the rim does not keep pushing down
  (a push at rest teaches nothing, see "Findings") but backs off and comes
  again: four times down toward 0.95 (onto the chamfer, pressing with
  the hand's lead, ~14 N, until the hand's patience of 2 s ends) and back
  up to 0.78, then once toward 0.98 (~20 N) and back to 0.8, each
  approach learning the lateral offset above the entry from the hand and,
  on the chamfer, from the contact.  With the compliant wrist the part
  slides off the chamfer into the bore on these approaches (to progress
  ~0.93, 10-15 mm deep, 15 N peak), so the entry pass also teaches the
  bore's upper part; the plan is the rigid part's, unchanged.  The
  lateral transfer (progress 0.3-0.7) is left out: turning at 0.6 made
  its error grow (3.2 -> 4.2 mm over two passes at
  kappa 0.2), part of the offset there lying along the path, where d' of
  eq (22) sees nothing.
* **Orientation in contact** (``contact_learns_orientation``, on): the
  moment of d' in contact is mostly the lateral wall force times its
  lever, which the force channel learns too; learned as a rotation it
  tilts the part (0.011 rad after the default entry pass; 0.047 rad, 2.7
  degrees, after a push 12 mm into the bore, which jams a 40 mm part in a
  0.3 mm clearance).  Off, the default plan's replay went less deep (3.2
  against 11.5 mm, one run each; see "Findings"), so it stays on.
* **Contact force** in the metrics: the plant's point-contact forces on
  the part's body (:class:`~kinrefine.systems.tcp_signals.ContactForceOnBody`;
  the peg's body with the rigid part).  ``wrist_deflection_max_m`` per
  pass and in the replay: the device's largest lateral deflection.
* **Stability criterion** (:func:`contact_oscillation`): the RMS of the
  contact force's fast part (minus a 50 ms moving average) in 0.1 s
  windows in contact stays below 2 N and does not grow.

Findings (measured on the 2-core machine, shared; the harness of the
runs was the session loop of :func:`run_ur10_assembly`).

With the compliant wrist (the defaults):

* Defaults (``kinrefine simulate ur10-assembly``; kappa 0.05 in contact,
  the rigid part's pass plan): the attempt trips at progress 0.878, 0.6
  mm above the entry, 69 N (rigid: 122-135 N).  Lateral error [mm] at
  progress 0.8 / 0.85 / 0.87 / 0.88 (entry) / 0.9 / 0.95 / 1.0 after pass
  2: 0.11 / 1.01 / 1.69 / 2.03 / 2.61 / 3.46 / 3.60 (the free-space
  passes touch nothing: as rigid); after the entry pass: 0.15 / 0.24 /
  0.37 / 0.33 / 0.24 / 2.96 / 3.48.  Entry pass: 15.4 N peak, 11
  reversals in 72.6 s (the operator's turns), fast-part RMS 1.37 N max
  over 275 windows, growth 0.22: stable.  Replay: 29.8 mm deep, 18.2 N
  peak, not tripped, stable (1.29 N, growth 0.01): success.  The device
  deflects up to 3.0 mm: the bore below 0.9 is not taught (2.96-3.48 mm)
  and the walls guide the part there with ~15 N through the device
  (friction ~4.5 N), which the rigid arm met with 60-110 N.  106 s
  simulated in 98-102 s (realtime factor ~1.05).
* Without the entry pass the device alone suffices: the two free-space
  passes leave the entry 2.03 mm off, inside the chamfer's 2.3 mm capture,
  and the replay inserts 29.7 mm at 20.7 N (three free passes: entry
  1.68 mm, 29.8 mm, 18.2 N).  The entry pass brings the entry into the
  clearance, so the part no longer lands on the chamfer's edge.
* The contact gain on the default plan (entry error at 0.88, replay):
  kappa 1.0 (the rigid default): 1.57 mm (0.8 spoiled to 1.04 mm),
  tripped on the chamfer, 5.9 mm deep, 43.2 N impact spike; 0.2: 1.63 mm
  (overshot), 29.8 mm, 19.3 N; 0.1: 0.90 mm, 29.8 mm, 22.0 N; 0.05
  (default): 0.33 mm, 29.8 mm, 18.2 N; 0.025: 0.13 mm (0.9: 0.78 mm),
  29.8 mm, 18.7 N.  Measuring the signed error shows why the larger
  gains fail: the entry is corrected *past* the bore's axis (kappa 0.2
  at 0.88: target minus path (+1.66, -1.12) mm after pass 2, (-1.34,
  +0.93) mm after the entry pass).
* Bore passes (after the two free-space passes; 0.85 -> 1.0 at 0.03 /s,
  back to 0.8 at 0.1 /s): the walls teach the bore as the phase runs
  through it (kappa 1.0: 0.95 / 1.0 from 3.46 / 3.60 to 0.28 / 0.36 mm),
  but the same overshoot spoils the path above: 0.8 at 3.0 mm (signed
  (-2.44, +1.75)), the entry 1.73 mm; replay 13.2 mm, tripped at 31.2 N.
  Followed by a free-space pass: entry 2.55 mm, replay on the chamfer
  (34.9 N).  kappa 0.3: entry 2.44 mm (overshot), replay on the rim (37
  N).  kappa 1.0 times min(|nu|, 1): 0.88 at 4.26 mm (overshot), rim (80
  N).  Sweeping the bore upwards slowly (down at 0.1 /s, up at 0.03 /s,
  kappa 1.0): 0.8 at 8.3 mm, replay 15.1 mm, 30.4 N.  kappa 0.1: 0.84 /
  0.5 / 1.74 / 3.35 mm at 0.88 / 0.9 / 0.95 / 1.0, replay 29.7 mm, 20.8 N
  (success); a second such pass: 1.54 / 1.64 / 0.98 / 2.76 (the entry's
  overshoot grows), replay 29.7 mm, 17.3 N (success).  So the learner
  (the filtered regressor of eq 25, not changed here) can teach the bore
  only gently; a pass plan that teaches the whole bore without spoiling
  the entry was not found, and the device makes it unnecessary for the
  success metric.

Rigid part (``compliant_wrist`` off; everything below was measured
before the device, when the defaults had kappa 1.0 in contact:
"defaults" there mean those):

* **The part did not touch the housing before** (fixed): the peg's
  collision ids were read with GetCollisionGeometriesForBody *before* the
  part was registered on the same body, and those ids refer into the
  plant's vector, which the registration reallocated; the list then read
  the part's id, so the filter excluded the part from the housing and the
  peg's 30 mm box (corners at 21.2 mm, outside the 20.3 mm bore) sat on
  the rim (probe: at 0.46 mm off the axis the box touched four wall tops
  at 0.13 mm below the entry, where the chamfered part touches nothing).
  :func:`peg_geometries` now reads the ids after the part and copies them
  into the GeometrySet at once; a test checks the filter.  Every finding
  below marked "(before the fix)" was measured with the box on the rim:
  the chamfer never acted, and what looked like "stuck on the chamfer"
  was the box.  Re-measured with the fix, the old defaults (four
  approaches to 0.9, kappa 0.3 in contact): entry error 0.98 mm as
  before, entry pass 5.8 N peak (the part rests 0.5-1.2 mm into the
  chamfer at the hand's ~4 N push), replay 1.1 mm into the entry, trips at
  82.8 N.
* Realtime factor 0.4-1.1 (0.5-0.9 typical; lower while other jobs run):
  C++ plant, IK QP and inverse dynamics ~0.5 ms per step, the Python
  systems the rest.  No resynchronisation storms on defaults.
* The attempt trips the 30 N guard at progress 0.877, 0.9 mm above the
  entry (the rim), with a 122-135 N impact peak: the stiff arm's 10 ms
  lag at ~0.1 m/s against 3.8e4 N/m.  The contact's upward push then
  drives nu negative (eq 18 reads the contact wrench) and the policy backs
  off to zero force.
* Free-space learning.  The earlier "weak learning" (3.6 -> 3.4 mm at
  0.85) was the button: the contact kappa (0.05 against 800 N/m) applied
  from progress 0.8, i.e. over the whole descent.  With the free-space
  gain down to 0.87, lateral error of the refined policy after passes 1
  and 2 [mm] (progress: 0.7, 0.8, 0.85, 0.87, 0.88, 0.9, 0.95):
  kappa 0.5 x |nu|: 0.41, 0.24, 1.20, 2.04, 2.41, 2.97, 3.53 and
  0.52, 0.12, 1.01, 1.69, 2.03, 2.61, 3.46; constant kappa 0.5 (turning
  at 0.6 and 0.86): 0.8 mm 3.38 -> 0.59, 0.85 mm 2.40 -> 0.42, but 0.6
  3.2 -> 7.0 mm (growing at the turn).  The error *below* the last turn
  is the problem: the part's position at progress s is set by the forcing
  up to ~0.08 earlier (the transformation system's lag), and the operator
  cannot guide below the entry before the part is in the bore, so at the
  entry (0.88) the error stays ~2 mm and it grows to 3.5 mm at the
  insertion depth, which only contact can teach.
* In contact the stiff robot cannot learn with the phase at rest (before
  the fix; still so after it, on the chamfer's edge).  On the
  chamfer or the rim the operator's push and the contact's balance; with
  the reversal hysteresis nu is held at exactly 0, the learner is gated
  (rls_learner: learning needs nu != 0) and, more fundamentally, the
  CDMP's transformation system runs in scaled time nu / tau, so a learned
  forcing would not reach the pose anyway.  Measured: 28.4 N for 40 s,
  the lateral contact force never learned away.  Only phase motion
  (approach, back off, approach: deliberate turns) teaches in contact.
* Defaults (``kinrefine simulate ur10-assembly``; kappa 1.0 in contact,
  four approaches toward 0.95 and one toward 0.98): lateral error at
  progress 0.8 / 0.85 / 0.87 / 0.88 (entry) / 0.9 / 0.95 / 1.0 [mm] after
  pass 2: 0.13 / 1.02 / 1.69 / 2.02 / 2.60 / 3.46 / 3.60; after the entry
  pass: 0.05 / 0.04 / 0.04 / 0.18 / 0.88 / 3.34 / 3.55.  Position RMS 2.58
  -> 1.99 -> 1.95 -> 1.86 mm.  Entry pass: peak contact 29.2 N, 11
  reversals in 72 s (the operator's turns), fast-part RMS 0.41 N max over
  260 windows, but growth 6.65 (last window over first: both at noise
  level, the first 0.06 N), so :func:`contact_oscillation` calls the
  session's contact not stable although nothing chatters.  Replay: the
  chamfer catches the part, it enters 11.5 mm and jams on the bore's
  untaught part (0.9: 0.88 mm, 0.95: 3.3 mm off; 0.3 mm clearance plus
  the ~0.8 mm a 30 N wall force deflects): the guard trips at 33.6 N.
  The same plan with contact_learns_orientation off: entry 0.34 mm, 0.9:
  1.08 mm, replay 3.2 mm deep, trips at 31.9 N.  105 s simulated in
  165-205 s (realtime factor 0.5-0.65 while two other sessions ran).
* What blocks the bore.  (1) On the chamfer's lower edge the hand's push
  and the contact balance within the reversal hysteresis, nu = 0 and
  nothing is learned: with legs toward 0.98 or 1.0 the part stays at
  progress 0.882-0.883, 1.6-2.3 mm into the entry, 0.5-0.9 mm off the
  axis (the robot's slow-phase pose, not the nu = 1 rollout's 0.2-0.3
  mm), at 20-37 N, for as long as the leg lasts (100 s: no change).
  (2) When the part does go in (push_gain 300 N, legs toward 0.98: 12.6
  and 15.5 mm deep at progress 0.90, 60-64 N of wall force) the walls
  teach the bore (0.9: 0.39 and 0.84 mm after), but the filtered
  regressor credits the wall force to the kernels that set the pose
  there, up to ~0.08 earlier, i.e. the entry's: the entry error rose
  0.2-0.4 -> 0.85-1.21 mm and the replay landed on the rim (depth 0,
  119-127 N).  Teaching 0.9-1.0 needs the phase to run through the bore
  with nu > 0 without re-teaching the entry; not found.
* **Bore passes** (measured after the defaults' entry pass, on a
  continuation harness: a fresh station whose initial policy is the
  default session's refined one, the intended path still made from the
  original policy, the attempt then being the default replay; one extra
  pass, then the replay; not a code path of this module).  The default
  session itself reproduced the numbers above (0.88 / 0.9 / 0.95 / 1.0: 0.18 /
  0.88 / 3.34 / 3.55 mm, replay 11.5 mm, 33.6 N; 105 s simulated in 116
  s).  Lateral error [mm] at progress 0.88 / 0.9 / 0.95 after the extra
  pass, replay depth and peak:

  - legs 0.93, 0.89, 0.96, 0.9, 1.0 (dwell 3 s), push_gain 300, the
    contact gain not following nu, contact_learns_orientation off: the
    part stalls at progress 0.894-0.911 (28-85 N); the turns inside the
    bore never happen (a lead of 0.005 pushes 1.5 N, far inside the 17.7
    N reversal band); with the phase nearly at rest the learner winds up:
    10.2 / 8.8 / 0.41, the replay on the rim (157 N).
  - the same with the kernel regressor (eq 25 as written; legs from 0.8
    toward 0.95, 0.97, 1.0): every approach stalls at 0.90 (37-73 N);
    1.66 / 0.49 / 2.49 (0.85: 3.19), replay on the rim (92 N).
  - filtered regressor (those legs), the contact gain times min(|nu|,
    1), push_gain 500: the entry is kept, but in the bore nu is ~0.02
    and nothing is learned: 0.05 / 0.82 / 3.51, replay 13.4 mm, 34.6 N.
  - the contact gain times min(|nu| / 0.1, 1) (a patched
    scheduled_gain, no option of the scenario; the same legs): 0.75 / 0.16
    / 3.10; the replay trips on the chamfer (0.7 mm deep, 125 N).  So an
    entry error of 0.75 mm, well inside the chamfer's 2.3 mm capture,
    already fails: the replay meets the chamfer at ~0.1 m/s and the impact
    passes 30 N.  The replay needs the entry inside the clearance, not
    inside the capture.  Entry approaches after it with that gain and
    push_gain 500 park on the chamfer at 0.881 with nu = 0 at 57 N for 60
    s.
  - then the default entry approaches (four toward 0.95, push_gain 200,
    the default gains): 0.36 / 0.60 / 3.67, replay 16.4 mm (the deepest
    measured), 35.9 N, fast-part RMS 2.11 N.  Another such bore pass and
    entry pass: 0.61 / 0.34 / 3.36 (replay on the rim, 137 N), then 0.69
    / 0.11 / 3.18 (rim, 142 N): alternating does not converge, the entry
    drifts and the bore at 0.95 hardly moves.
  - reversal_threshold 0.2 (a 6.7 N band; first measured after the fix),
    the gain times min(|nu| / 0.1, 1), push_gain 300, legs 0.93, 0.895,
    0.95, 0.9, 0.97, 0.9, 1.0: the turns still do not happen in the bore
    (the robot, stalled, is within the tolerance of each turn when its leg
    begins; progress 0.883 -> 0.905 monotonically); 0.13 / 0.58 / 3.27,
    replay 15.0 mm, 36.2 N.  With min(|nu| / 0.03, 1), push_gain 500, two
    legs toward 1.0: the first reaches 0.915 (110 N, the deepest guided),
    the second parks on the chamfer at 0.879 with nu = 0 at 46 N for 50 s;
    replay on the rim (146 N).
  - alpha_z 96 instead of 48 (the transformation system's lag halved;
    defaults otherwise): 0.32 / 1.01 / 3.48, replay 9.2 mm, 33.8 N.

  No guided pass got the part below progress 0.915 (~17 mm); the error
  at 0.95-1.0 (26-30 mm deep) stays the housing's offset.  The loop that
  blocks it: in the bore the phase advances only when the hand's push
  beats the wall's friction (mu 0.3; 60-110 N of contact force), which falls
  only when the policy's lateral pose is corrected, and a learned
  correction reaches the pose only as the phase advances (scaled time,
  "In contact the stiff robot cannot learn with the phase at rest"):
  learning at the stalled phase either winds up (full gain) or is nil
  (gain following nu), and the end pose cannot be pressed on because
  the part never gets there.  A scheduled gain helps only in between (a
  few mm of replay depth per bore pass at best); what is missing is a
  correction that acts on the pose at once (not in the paper's method).
* Not tried after the fix: a minimum interval between reversals and k1
  scheduled lower in contact (reversal_threshold 0.2: "Bore passes").
  Both act on chatter of the tangential loop, and with the fix no plan
  above chattered (0-1 reversals per 1.5 s, the operator's turns;
  fast-part RMS <= 1.8 N); k1 does not change the force balance of (1).
* Nine approaches to 0.9 instead of four (before the fix): entry error
  0.53 mm (0.85: 0.11, 0.87: 0.29, 0.9: 1.45 mm), still falling about
  geometrically; 16.5 N peak, stable (228 windows), 19 reversals in 97.6
  s; 130 s simulated in 119 s.  The replay tripped on the rim (133 N).
* Passes pressing deeper (before the fix: to 0.92, 0.95, 1.0 with
  wiggles) ran for over 600 s of wall time without finishing; with nine
  approaches and legs to 0.95 and 1.0 the box sat on the rim at 27 N for
  70 s (nu = 0, no reversal).
* With k1 = 0.1 /N (before the fix; turns of 0.04 possible at reversal
  0.5) the operator can wiggle at the entry (to 0.9, back to 0.86, three
  times): the first approaches press 38 N with 6-9 reversals each, the
  later ones chatter (40 reversals a second, 70-110 N) as the learned
  forcing winds up: the tangential loop (stiff contact, k1 x k_eff x path
  speed ~ 370 /s against the arm's 10 ms lag), as the paper's "similar
  issue ... in the tangential direction" says.  Not re-measured.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.common import MemoryFile
from pydrake.common.eigen_geometry import Quaternion
from pydrake.geometry import (
    CollisionFilterDeclaration,
    Convex,
    Cylinder,
    GeometrySet,
    InMemoryMesh,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.multibody.tree import (
    FixedOffsetFrame,
    PrismaticJoint,
    PrismaticSpring,
    RevoluteJoint,
    RevoluteSpring,
    SpatialInertia,
)
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from kinrefine.diagrams.pass_plan import LegProgress, legs_of_passes, run_pass_plan
from kinrefine.diagrams.path_plots import (
    draw_bore_section,
    draw_policy_paths,
    pass_policies,
)
from kinrefine.diagrams.point_refinement import policy_error, write_metrics
from kinrefine.diagrams.scenario_files import (
    check_integer,
    check_number,
    check_passes,
    check_vector,
)
from kinrefine.diagrams.station_run import (
    StationRun,
    run_autonomously,
    solve_start_ik,
    start_station,
)
from kinrefine.models.demonstrations import Demonstration, peg_in_hole_approach
from kinrefine.models.environments import (
    ACTUATOR_RADIUS,
    Bore,
    add_actuator_housing,
    contact_properties,
    effective_normal_stiffness,
)
from kinrefine.models.tools import add_tool
from kinrefine.models.ur10 import add_ur10
from kinrefine.systems.autonomous_drive import AutonomousDrive
from kinrefine.systems.cdmp import CartesianDmp
from kinrefine.systems.frenet_serret import frame_at_path_start
from kinrefine.systems.human_operator import (
    HumanOperator,
    Leg,
    OperatorParams,
    TargetPath,
)
from kinrefine.systems.phase_controller import PhaseControllerParams
from kinrefine.systems.point_wrench_applier import PointWrenchApplier
from kinrefine.systems.refinement_stack import RefinementStack
from kinrefine.systems.rls_learner import RlsParams, wrench_gain
from kinrefine.systems.stiff_arm import StiffArmParams, make_stiff_arm, tcp_compliance
from kinrefine.systems.tcp_signals import (
    ContactForceOnBody,
    SensorWrenchAtTcp,
    TcpVelocity,
)

TIME_STEP = 1e-3
FS_MIN_SPEED = 0.01
"""Path speed at nu = 1 below which the Frenet-Serret frame holds [m/s]
(as in :mod:`kinrefine.diagrams.point_refinement`)."""

DEMONSTRATION_END = np.array((0.55, -0.05, 0.22))
"""Where :func:`peg_in_hole_approach` ends, in its own frame [m]."""


@dataclass
class Ur10AssemblyScenario:
    """The assembly session on the UR10.

    Attributes:
        num_kernels: N of the policy.
        demonstration_duration_s: tau of the taught policy [s].
        entry_position_m: the bore's entry H0 where the policy was taught.
        housing_offset_m: the housing's displacement from H0 [m].
        housing_tilt_deg: its tilt about world x at the entry [deg].
        insertion_depth_m: the policy's depth of E below the entry [m].
        bore_depth_m, clearance_m: the bore (add_actuator_housing).
        part_length_m: length of the actuator part [m].
        part_chamfer_m: 45-degree chamfer of the part's tip edge [m]
            (0: a plain Cylinder).
        compliant_wrist: the part hangs from the gripper on a
            remote-centre-compliance device (module docstring, "The
            compliant wrist"); False: the part is rigid on the peg's body.
        part_mass_kg: the part's mass with the device's moving plate [kg]
            (only with the compliant wrist: rigid, the peg's mass stands
            for it).
        wrist_lateral_stiffness: the device's stiffness along the tool's
            x and y at the compliance centre (the part's tip) [N/m].
        wrist_rotational_stiffness: about x and y at that centre [N m/rad].
        wrist_lateral_damping, wrist_rotational_damping: [N s/m],
            [N m s/rad].
        contact_stiffness: point stiffness of the part and the housing
            [N/m] (5e4 N/m in series).
        force_limit_N: the guard of autonomous execution [N].
        depth_tolerance_m: |depth - insertion_depth_m| for success [m].
        blend_start, blend_end: progress over which the intended path
            turns from the policy to the displaced one.
        passes: each pass a list of (target progress, speed
            [progress/s]) or (target progress, speed, dwell [s]).
        learning_fraction: kappa of the contact K_l (wrench_gain against
            the contact's effective stiffness,
            :func:`effective_contact_stiffness`).
        free_space_learning_fraction: kappa while the button is pressed
            (wrench_gain against the hand's stiffness).
        button_release_progress: the progress beyond which the contact
            K_l applies.
        free_gain_follows_nu, contact_gain_follows_nu: scale that K_l by
            min(|nu|, 1) (:func:`scheduled_gain`).
        contact_learns_orientation: whether the contact K_l learns from
            the moment of d' (False: its rotational part is 0; module
            docstring, "Orientation in contact").
        gain_period_s: how often the session loop sets K_l [s].
        operator, phase_controller: the hand and eq (18)'s gains.
        max_session_time: simulated limit of the guided session [s].
    """

    num_kernels: int = 30
    demonstration_duration_s: float = 5.0
    entry_position_m: tuple[float, float, float] = (0.70, 0.16, 0.30)
    housing_offset_m: tuple[float, float, float] = (0.003, -0.002, 0.0)
    housing_tilt_deg: float = 0.0
    insertion_depth_m: float = 0.030
    bore_depth_m: float = 0.050
    clearance_m: float = 0.3e-3
    part_length_m: float = 0.08
    part_chamfer_m: float = 2e-3
    compliant_wrist: bool = True
    part_mass_kg: float = 0.2
    wrist_lateral_stiffness: float = 5e3
    wrist_rotational_stiffness: float = 50.0
    wrist_lateral_damping: float = 20.0
    wrist_rotational_damping: float = 0.1
    contact_stiffness: float = 1e5
    force_limit_N: float = 30.0
    depth_tolerance_m: float = 1e-3
    blend_start: float = 0.3
    blend_end: float = 0.7
    passes: list[list[list[float]]] = field(
        default_factory=lambda: [
            [(0.7, 0.15), (0.8, 0.1), (0.875, 0.04)],
            [(0.7, 0.15), (0.8, 0.1), (0.875, 0.04)],
            [(0.7, 0.15), (0.85, 0.1)]
            + [(0.95, 0.03), (0.78, 0.1)] * 4
            + [(0.98, 0.02), (0.8, 0.1)],
        ]
    )
    learning_fraction: float = 0.05
    free_space_learning_fraction: float = 0.5
    button_release_progress: float = 0.87
    free_gain_follows_nu: bool = True
    contact_gain_follows_nu: bool = False
    contact_learns_orientation: bool = True
    gain_period_s: float = 0.01
    operator: OperatorParams = field(
        default_factory=lambda: OperatorParams(tolerance=0.003, patience=2.0)
    )
    phase_controller: PhaseControllerParams = field(
        default_factory=lambda: PhaseControllerParams(
            k1=0.03, k2=0.2, reversal_threshold=0.5
        )
    )
    max_session_time: float = 130.0

    def __post_init__(self):
        # Scenario files (kinrefine.diagrams.scenario_files): legs as lists,
        # so that a file's plan equals the default; messages name the field.
        self.passes = [[[float(v) for v in leg] for leg in p] for p in self.passes]
        check_passes("passes", self.passes, dwell=True)
        check_integer("num_kernels", self.num_kernels, low=2)
        for name in ("entry_position_m", "housing_offset_m"):
            setattr(self, name, check_vector(name, getattr(self, name)))
        check_number("housing_tilt_deg", self.housing_tilt_deg)
        for name in (
            "demonstration_duration_s",
            "clearance_m",
            "part_length_m",
            "part_mass_kg",
            "wrist_lateral_stiffness",
            "wrist_rotational_stiffness",
            "contact_stiffness",
            "force_limit_N",
            "depth_tolerance_m",
            "gain_period_s",
            "max_session_time",
        ):
            check_number(name, getattr(self, name), low=0.0, low_open=True)
        check_number("part_chamfer_m", self.part_chamfer_m, low=0.0)
        for name in ("wrist_lateral_damping", "wrist_rotational_damping"):
            check_number(name, getattr(self, name), low=0.0)
        for name in ("learning_fraction", "free_space_learning_fraction"):
            check_number(name, getattr(self, name), low=0.0, high=1.0)
        check_number(
            "button_release_progress", self.button_release_progress, low=0.0, high=1.0
        )
        if not self.bore_depth_m > self.insertion_depth_m > 0.0:
            raise ValueError(
                "need bore_depth_m > insertion_depth_m > 0, got "
                f"{self.bore_depth_m!r}, {self.insertion_depth_m!r}"
            )
        if not 0.0 <= self.blend_start < self.blend_end <= 1.0:
            raise ValueError("need 0 <= blend_start < blend_end <= 1")


def nominal_entry(scenario: Ur10AssemblyScenario) -> RigidTransform:
    """X_WH0: the bore's entry where the policy was taught, z up."""
    return RigidTransform(np.asarray(scenario.entry_position_m, dtype=float))


def housing_pose(scenario: Ur10AssemblyScenario) -> RigidTransform:
    """X_WH: the displaced housing, shifted and tilted about world x at the entry."""
    X_WH0 = nominal_entry(scenario)
    R = RotationMatrix.MakeXRotation(math.radians(scenario.housing_tilt_deg))
    return RigidTransform(
        R, X_WH0.translation() + np.asarray(scenario.housing_offset_m, dtype=float)
    )


def assembly_demonstration(scenario: Ur10AssemblyScenario) -> Demonstration:
    """The taught insertion: the bundled approach, ending inserted at H0."""
    demo = peg_in_hole_approach(duration=scenario.demonstration_duration_s)
    end = nominal_entry(scenario).translation() - np.array(
        (0.0, 0.0, scenario.insertion_depth_m)
    )
    return Demonstration(t=demo.t, p=demo.p + (end - DEMONSTRATION_END), q=demo.q)


def fit_policy(scenario: Ur10AssemblyScenario) -> CartesianDmp:
    """The taught policy: N kernels fitted to :func:`assembly_demonstration`."""
    demo = assembly_demonstration(scenario)
    return CartesianDmp.fit(demo.t, demo.p, demo.q, num_kernels=scenario.num_kernels)


def intended_path(dmp: CartesianDmp, scenario: Ur10AssemblyScenario) -> TargetPath:
    """The operator's target: the policy's path moved with the housing.

    X_WT_target(s) = X_blend(w(s)) X_WT_policy(s), X_blend(1) = X_WH X_WH0^-1
    (the displacement of the housing), w a minimum-jerk step over
    [blend_start, blend_end].
    """
    rollout = dmp.rollout(TIME_STEP, 1.0)
    base = TargetPath.from_rollout(rollout)
    X_WH = housing_pose(scenario)
    pivot = nominal_entry(scenario).translation()
    shift = X_WH.translation() - pivot
    angle_axis = X_WH.rotation().ToAngleAxis()
    axis, angle = angle_axis.axis(), angle_axis.angle()
    p = np.empty_like(base.p)
    q = np.empty_like(base.q)
    span = scenario.blend_end - scenario.blend_start
    for k, sigma in enumerate(base.progress):
        u = float(np.clip((sigma - scenario.blend_start) / span, 0.0, 1.0))
        w = u**3 * (10.0 - 15.0 * u + 6.0 * u**2)
        # w of the housing's move: its rotation about the nominal entry, then
        # its shift (w = 1: X_WH X_WH0^-1, the move of the housing itself).
        half = 0.5 * w * angle
        R = RotationMatrix(Quaternion(math.cos(half), *(math.sin(half) * axis)))
        X_blend = RigidTransform(R, pivot - R @ pivot + w * shift)
        X_WT = X_blend @ RigidTransform(Quaternion(base.q[k]), base.p[k])
        p[k] = X_WT.translation()
        q[k] = X_WT.rotation().ToQuaternion().wxyz()
    return TargetPath(progress=base.progress, p=p, q=q)


def _legs(scenario: Ur10AssemblyScenario):
    legs, pass_of_leg = legs_of_passes(scenario.passes)
    if not legs:
        # An operator who never takes hold (the replay station).
        legs.append(Leg(to=1.0, speed=0.2))
        pass_of_leg.append(-1)
    return legs, pass_of_leg


def learning_gain(
    dmp: CartesianDmp,
    scenario: Ur10AssemblyScenario,
    fraction=None,
    reference_stiffness=None,
):
    """K_l of d' (eq 22): ``fraction`` (default the scenario's contact
    kappa) of :func:`~kinrefine.systems.rls_learner.wrench_gain` against
    ``reference_stiffness`` (default the operator's hand, 800 N/m)."""
    fraction = scenario.learning_fraction if fraction is None else fraction
    if reference_stiffness is None:
        reference_stiffness = scenario.operator.translational_stiffness
    return wrench_gain(
        dmp.gains,
        fraction,
        reference_stiffness=reference_stiffness,
        reference_rotational_stiffness=scenario.operator.rotational_stiffness,
    )


def scheduled_gain(K_free, K_contact, progress, nu, scenario) -> np.ndarray:
    """The learner's K_l at a tick (module docstring, "The button").

    Before ``button_release_progress``: K_free times min(|nu|, 1) (the
    critical gain of the loop is nearly proportional to |nu|,
    :mod:`~kinrefine.systems.gain_scheduler`); beyond it K_contact,
    times min(|nu|, 1) too if ``contact_gain_follows_nu``.
    """
    scale = min(abs(float(nu)), 1.0)
    if progress < scenario.button_release_progress:
        return K_free * (scale if scenario.free_gain_follows_nu else 1.0)
    return K_contact * (scale if scenario.contact_gain_follows_nu else 1.0)


@dataclass
class Ur10Station:
    """The built diagram and handles to its systems and loggers."""

    diagram: object
    plant: MultibodyPlant
    robot: object
    tool: object
    arm: object
    housing: Bore
    part_geometry_id: object
    compliant: CompliantPart | None
    stack: RefinementStack
    operator: HumanOperator
    drive: AutonomousDrive
    loggers: dict
    pass_of_leg: list
    target: TargetPath
    X_WH: RigidTransform
    dmp: CartesianDmp
    K_l: np.ndarray


PART_SIDES = 48
"""Sides of the polygonal part (vertices on the radius: 4 um inside between)."""


def part_obj(radius: float, length: float, chamfer: float, sides: int = PART_SIDES):
    """OBJ text of the part in its frame C: z from -length/2 to +length/2,
    the tip at +length/2, its edge chamfered at 45 degrees by ``chamfer``."""
    rings = [(radius, -0.5 * length), (radius, 0.5 * length - chamfer)]
    rings.append((radius - chamfer, 0.5 * length))
    lines = []
    for r, z in rings:
        for k in range(sides):
            a = 2.0 * math.pi * k / sides
            lines.append(f"v {r * math.cos(a)!r} {r * math.sin(a)!r} {z!r}")
    # Any faces will do: Drake takes the convex hull of the vertices.
    for ring in range(len(rings) - 1):
        for k in range(sides):
            a, b = ring * sides + k + 1, ring * sides + (k + 1) % sides + 1
            lines.append(f"f {a} {b} {b + sides} {a + sides}")
    lines.append("f " + " ".join(str(k + 1) for k in reversed(range(sides))))
    top = (len(rings) - 1) * sides
    lines.append("f " + " ".join(str(top + k + 1) for k in range(sides)))
    return "\n".join(lines) + "\n"


def _part_shape(scenario: Ur10AssemblyScenario):
    length = scenario.part_length_m
    if scenario.part_chamfer_m > 0.0:
        text = part_obj(ACTUATOR_RADIUS, length, scenario.part_chamfer_m)
        return Convex(InMemoryMesh(mesh_file=MemoryFile(text, ".obj", "part")))
    return Cylinder(ACTUATOR_RADIUS, length)


def _register_part(plant, body, X_BC, scenario: Ur10AssemblyScenario):
    shape = _part_shape(scenario)
    plant.RegisterVisualGeometry(
        body, X_BC, shape, "actuator_part_visual", np.array((0.8, 0.8, 0.85, 1))
    )
    return plant.RegisterCollisionGeometry(
        body,
        X_BC,
        shape,
        "actuator_part_collision",
        contact_properties(stiffness=scenario.contact_stiffness),
    )


def add_actuator_part(plant, tool, scenario: Ur10AssemblyScenario):
    """The actuator tube as the tool's working end (module docstring).

    Returns the part's collision geometry id; the peg's own collision
    geometry stays on the body (:func:`peg_geometries` names it, to be
    excluded from the housing).  Rigid on the peg's body; with
    ``scenario.compliant_wrist`` see :func:`add_compliant_part`.
    """
    X_SC = RigidTransform([0.0, 0.0, tool.length - 0.5 * scenario.part_length_m])
    return _register_part(plant, tool.body, X_SC, scenario)


WRIST_LINK_MASS = 1e-3
"""Mass of each of the compliance device's three intermediate links [kg]
(the chain of four joints needs bodies between them; 1 g each, a
sphere of 5 mm, keeps the articulated inertias regular)."""


@dataclass(frozen=True, eq=False)
class CompliantPart:
    """What :func:`add_compliant_part` added.

    Attributes:
        body: the part's body P, its origin at the compliance centre (the
            part's tip, E at zero deflection), z along the tool.
        geometry_id: the part's collision geometry.
        joints: prismatic x, prismatic y, revolute x, revolute y (tool
            axes, at the centre), in the tool's model instance.
        mass: the moving mass below the device (part and links) [kg].
        p_SCm: its centre of mass at zero deflection, in S [m].
        lateral_stiffness: of the device at the centre [N/m].
    """

    body: object
    geometry_id: object
    joints: tuple
    mass: float
    p_SCm: np.ndarray
    lateral_stiffness: float


def add_compliant_part(plant, tool, scenario: Ur10AssemblyScenario) -> CompliantPart:
    """The part on a remote-centre-compliance device under the peg's body.

    A chain peg -> prismatic x -> prismatic y -> revolute x -> revolute y
    -> part, all joint frames at the compliance centre (E, the part's tip
    at zero deflection; tool axes), each joint with a linear spring
    (PrismaticSpring, RevoluteSpring) and its damping: a lateral force at
    the tip translates the part, a moment about the tip turns it (the
    RCC's decoupling).  Axial and torsional directions are rigid (the
    device's axial stiffness is orders above its lateral one).  The bodies
    are in the tool's model instance, so the arm's state stays the arm's
    joints only and the replay (which sets the arm's positions) draws the
    part undeflected.
    """
    instance = tool.body.model_instance()
    length = scenario.part_length_m
    X_SE = tool.frame_E.GetFixedPoseInBodyFrame()
    link_inertia = SpatialInertia.SolidSphereWithMass(WRIST_LINK_MASS, 0.005)
    names = ("wrist_x", "wrist_y", "wrist_rx")
    links = [plant.AddRigidBody(f"{n}_link", instance, link_inertia) for n in names]
    # The part's inertia about its tip P: a solid cylinder of part_mass_kg
    # (its centre C at -length/2 along z from the tip).
    p_PC = np.array((0.0, 0.0, -0.5 * length))
    M_CC = SpatialInertia.SolidCylinderWithMass(
        scenario.part_mass_kg, ACTUATOR_RADIUS, length, [0.0, 0.0, 1.0]
    )
    part = plant.AddRigidBody("actuator_part", instance, M_CC.Shift(-p_PC))
    centre = plant.AddFrame(
        FixedOffsetFrame("wrist_centre", tool.body.body_frame(), X_SE)
    )
    k, kr = scenario.wrist_lateral_stiffness, scenario.wrist_rotational_stiffness
    c, cr = scenario.wrist_lateral_damping, scenario.wrist_rotational_damping
    parents = [centre, *(link.body_frame() for link in links)]
    children = [*(link.body_frame() for link in links), part.body_frame()]
    joints = []
    for i, (parent, child) in enumerate(zip(parents, children)):
        axis = np.eye(3)[i % 2]
        if i < 2:
            joint = plant.AddJoint(
                PrismaticJoint(f"wrist_{'xy'[i]}", parent, child, axis, damping=c)
            )
            plant.AddForceElement(PrismaticSpring(joint, 0.0, k))
        else:
            joint = plant.AddJoint(
                RevoluteJoint(f"wrist_r{'xy'[i % 2]}", parent, child, axis, damping=cr)
            )
            plant.AddForceElement(RevoluteSpring(joint, 0.0, kr))
        joints.append(joint)
    geometry = _register_part(plant, part, RigidTransform(p_PC), scenario)
    mass = scenario.part_mass_kg + len(links) * WRIST_LINK_MASS
    p_SCm = X_SE.translation() + scenario.part_mass_kg * p_PC / mass
    return CompliantPart(
        body=part,
        geometry_id=geometry,
        joints=tuple(joints),
        mass=mass,
        p_SCm=p_SCm,
        lateral_stiffness=float(k),
    )


def sensor_tool(tool, compliant: CompliantPart | None):
    """The tool as the wrist sensor's load compensation sees it: the peg
    and, with the compliant wrist, the part below the device at zero
    deflection (a real cell identifies the whole payload under the
    sensor).  The controller's model keeps the peg only
    (:func:`~kinrefine.systems.stiff_arm.make_controller_plant` rebuilds the
    tool by kind): module docstring, "The compliant wrist"."""
    if compliant is None:
        return tool
    mass = tool.mass + compliant.mass
    p_SCm = (tool.mass * tool.p_SCm + compliant.mass * compliant.p_SCm) / mass
    return dataclasses.replace(tool, mass=mass, p_SCm=p_SCm)


def peg_geometries(plant, tool, part) -> GeometrySet:
    """The tool body's collision geometries other than the part, as a set.

    Read from the plant and copied into the GeometrySet at once: the ids
    GetCollisionGeometriesForBody returns refer into the plant's own
    vector, and a geometry registered on the body later reallocates it
    (a list taken before the part was registered read the *part's* id
    afterwards, so the housing was filtered against the part and collided
    with the peg's box).
    """
    ids = plant.GetCollisionGeometriesForBody(tool.body)
    return GeometrySet([i for i in ids if i != part])


def add_ur10_scene(builder, scenario: Ur10AssemblyScenario) -> dict:
    """The station's plant (1 ms) and SceneGraph in ``builder``, finalized:
    the UR10, the peg with the actuator part, the displaced housing, and
    the filter that keeps the peg's box out of the housing (only the part
    touches it).  Also what the replay draws.

    With ``scenario.compliant_wrist`` the part is its own body on the
    device (:func:`add_compliant_part`) and is kept off the peg and the arm
    too.

    Returns {"plant", "scene_graph", "robot", "tool", "part" (its collision
    geometry), "compliant" (:class:`CompliantPart` or None), "part_body",
    "housing", "X_WH"}.
    """
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=TIME_STEP)
    robot = add_ur10(plant)
    tool = add_tool(
        plant, robot, "peg", point_contact_stiffness=scenario.contact_stiffness
    )
    compliant = None
    if scenario.compliant_wrist:
        compliant = add_compliant_part(plant, tool, scenario)
        part = compliant.geometry_id
    else:
        part = add_actuator_part(plant, tool, scenario)
    X_WH = housing_pose(scenario)
    housing = add_actuator_housing(
        plant,
        X_WH=X_WH,
        clearance=scenario.clearance_m,
        depth=scenario.bore_depth_m,
        stiffness=scenario.contact_stiffness,
    )
    plant.Finalize()
    scene_graph.collision_filter_manager().Apply(
        CollisionFilterDeclaration().ExcludeBetween(
            peg_geometries(plant, tool, part),
            GeometrySet(list(housing.collision_geometry_ids)),
        )
    )
    if compliant is not None:
        # The part overlaps the peg's box and starts at the flange: keep it
        # off the peg and the arm (bodies joined through the device's links
        # are not adjacent, so SceneGraph would let them collide).
        arm_bodies = [
            plant.get_body(i) for i in plant.GetBodyIndices(robot.model_instance)
        ]
        scene_graph.collision_filter_manager().Apply(
            CollisionFilterDeclaration().ExcludeBetween(
                GeometrySet([part]),
                plant.CollectRegisteredGeometries([*arm_bodies, tool.body]),
            )
        )
    return {
        "plant": plant,
        "scene_graph": scene_graph,
        "robot": robot,
        "tool": tool,
        "part": part,
        "compliant": compliant,
        "part_body": tool.body if compliant is None else compliant.body,
        "housing": housing,
        "X_WH": X_WH,
    }


def make_ur10_station(
    dmp: CartesianDmp,
    scenario: Ur10AssemblyScenario,
    *,
    K_l=None,
    target_for: CartesianDmp | None = None,
) -> Ur10Station:
    """Build the UR10 assembly station around ``dmp``.

    Args:
        dmp: the policy the stack runs and refines.
        scenario: the session's parameters.
        K_l: the learner's gain (6,); default :func:`learning_gain`.
        target_for: the policy the intended path is made from (the
            original one; default ``dmp``).
    """
    original = dmp if target_for is None else target_for
    builder = DiagramBuilder()
    scene = add_ur10_scene(builder, scenario)
    plant, robot, tool, X_WH = (scene[k] for k in ("plant", "robot", "tool", "X_WH"))
    compliant = scene["compliant"]
    # The sensor compensates the whole payload under it; the arm's
    # controller rebuilds the peg only (sensor_tool).
    arm = make_stiff_arm(
        builder, plant, robot, sensor_tool(tool, compliant), StiffArmParams()
    )
    target = intended_path(original, scenario)
    K_l = learning_gain(dmp, scenario) if K_l is None else np.asarray(K_l, float)
    stack = builder.AddSystem(
        RefinementStack(
            dmp,
            phase_mode="wrench",
            displacement="d_prime",
            rls_params=RlsParams(K_l=tuple(K_l)),
            phase_params=scenario.phase_controller,
            time_step=TIME_STEP,
            min_speed=FS_MIN_SPEED,
            initial_frame=frame_at_path_start(dmp, min_speed=FS_MIN_SPEED),
        )
    )
    legs, pass_of_leg = _legs(scenario)
    operator = builder.AddSystem(
        HumanOperator(target, legs, scenario.operator, time_step=TIME_STEP)
    )
    drive = builder.AddSystem(
        AutonomousDrive(
            scenario.phase_controller,
            force_limit=scenario.force_limit_N,
            time_step=TIME_STEP,
        )
    )
    X_SE = tool.frame_E.GetFixedPoseInBodyFrame()
    at_tcp = builder.AddSystem(SensorWrenchAtTcp(X_SE))
    velocity = builder.AddSystem(TcpVelocity(tool.body.index(), X_SE.translation()))
    contact = builder.AddSystem(ContactForceOnBody(scene["part_body"].index()))
    applier = builder.AddSystem(
        PointWrenchApplier(tool.body.index(), X_SE.translation())
    )

    connect = builder.Connect
    for name in ("p_WD", "quaternion_WD"):
        connect(stack.GetOutputPort(name), arm.desired_pose.GetInputPort(name))
    connect(plant.get_body_poses_output_port(), velocity.GetInputPort("body_poses"))
    connect(
        plant.get_body_spatial_velocities_output_port(),
        velocity.GetInputPort("body_spatial_velocities"),
    )
    measured = {
        "p_WT": arm.p_WT_output(),
        "quaternion_WT": arm.quaternion_WT_output(),
        "V_WT": velocity.GetOutputPort("V_WT"),
    }
    for name, port in measured.items():
        connect(port, operator.GetInputPort(name))
    connect(measured["quaternion_WT"], stack.GetInputPort("quaternion_WT"))
    connect(stack.GetOutputPort("progress"), operator.GetInputPort("progress"))
    connect(arm.F_S_output(), at_tcp.GetInputPort("F_S"))
    # Variant (b): the stack reads the sensor (hand and contact), not the
    # hand; the drive adds its virtual push for autonomous execution.
    connect(at_tcp.GetOutputPort("F_T"), drive.GetInputPort("wrench_T"))
    connect(measured["quaternion_WT"], drive.GetInputPort("quaternion_WT"))
    connect(stack.GetOutputPort("t_p"), drive.GetInputPort("t_p"))
    connect(arm.F_S_output(), drive.GetInputPort("F_S"))
    connect(drive.GetOutputPort("F_T"), stack.GetInputPort("F_T"))
    connect(operator.GetOutputPort("wrench_W"), applier.get_input_port())
    connect(applier.get_output_port(), plant.get_applied_spatial_force_input_port())
    connect(
        plant.get_contact_results_output_port(),
        contact.GetInputPort("contact_results"),
    )

    def log(port):
        return LogVectorOutput(port, builder, publish_period=TIME_STEP)

    loggers = {
        "p_WT": log(measured["p_WT"]),
        "quaternion_WT": log(measured["quaternion_WT"]),
        "contact": log(contact.GetOutputPort("f_W")),
        "F_T": log(at_tcp.GetOutputPort("F_T")),
        "hand": log(operator.GetOutputPort("wrench_W")),
        "nu": log(stack.GetOutputPort("nu")),
        "progress": log(stack.GetOutputPort("progress")),
        "cdmp": log(stack.GetOutputPort("cdmp_state")),
        "leg": log(operator.GetOutputPort("leg")),
        # For the Meshcat replay (kinrefine.analysis.replay).
        "q": log(plant.get_state_output_port(robot.model_instance)),
        "frame": log(stack.GetOutputPort("R_WF")),
    }
    if compliant is not None:
        # The device's deflection: x, y [m], rx, ry [rad], then velocities.
        loggers["wrist"] = log(plant.get_state_output_port(tool.body.model_instance()))
    diagram = builder.Build()
    return Ur10Station(
        diagram=diagram,
        plant=plant,
        robot=robot,
        tool=tool,
        arm=arm,
        housing=scene["housing"],
        part_geometry_id=scene["part"],
        compliant=compliant,
        stack=stack,
        operator=operator,
        drive=drive,
        loggers=loggers,
        pass_of_leg=pass_of_leg,
        target=target,
        X_WH=X_WH,
        dmp=dmp,
        K_l=np.asarray(K_l, float),
    )


def solve_start_configuration(station: Ur10Station, plant_context) -> np.ndarray:
    """Joint angles with E at the policy's start pose (IK from q_home)."""
    x0 = station.dmp.initial_state()
    X_WE = RigidTransform(Quaternion(x0[6:10] / np.linalg.norm(x0[6:10])), x0[0:3])
    if station.compliant is not None:
        # The plant has the device's joints too: solve on the controller's
        # (arm and peg, the same kinematics of E).
        arm = station.arm
        return solve_start_ik(
            arm.controller_plant,
            arm.controller_plant.CreateDefaultContext(),
            arm.controller_tool.frame_E,
            X_WE,
            station.robot,
            "UR10",
        )
    return solve_start_ik(
        station.plant, plant_context, station.tool.frame_E, X_WE, station.robot, "UR10"
    )


def start_run(station: Ur10Station) -> StationRun:
    """The station in a fresh Simulator at the start configuration, ready
    for a session or a replay."""
    return start_station(station, solve_start_configuration)


def _run_autonomously(run: StationRun, max_time: float) -> dict:
    # Half a second for the transformation system to settle onto the end
    # pose (tau / 12.5 = 0.4 s); after a trip, 0.2 s for the stop to settle
    # (the contact's push backs the policy off).
    return run_autonomously(run, max_time, chunk=0.02, settle_s=0.5, after_trip_s=0.2)


def contact_oscillation(
    times, force, *, window_s: float = 0.1, smoothing_s: float = 0.05
) -> dict:
    """The stability criterion of the contact force: no growing oscillation.

    The oscillation is |f| minus its centred moving average over
    ``smoothing_s`` (the slow part the operator and the path set); its RMS
    over consecutive windows of ``window_s`` is the amplitude a(k).  Over
    the samples in contact (|f| > 0.5 N, windows with contact only):

    * ``amplitude_max_N``: max a(k);
    * ``growth``: a of the last contact window over a of the first (> 1:
      the oscillation grew);
    * ``stable``: amplitude_max_N below 2 N (a tenth of the operator's
      20 N push; a 1 kHz chatter between contact and separation at
      3.75e4 N/m is tens of newtons) and growth <= 1.

    Returns the dict above; with no contact, amplitude 0, growth 1, stable.
    """
    times = np.asarray(times, float)
    force = np.asarray(force, float)
    dt = float(np.median(np.diff(times))) if times.size > 1 else TIME_STEP
    width = max(1, round(smoothing_s / dt))
    kernel = np.ones(width) / width
    # Padded with the end values: zero padding would read the ends of a
    # contact as a jump.
    padded = np.pad(force, (width // 2, width - 1 - width // 2), mode="edge")
    slow = np.convolve(padded, kernel, mode="valid")
    fast = force - slow
    per_window = max(1, round(window_s / dt))
    amplitudes = []
    for start in range(0, force.size - per_window + 1, per_window):
        chunk = slice(start, start + per_window)
        if np.all(force[chunk] > 0.5):
            amplitudes.append(float(np.sqrt(np.mean(fast[chunk] ** 2))))
    if not amplitudes:
        return {"amplitude_max_N": 0.0, "growth": 1.0, "stable": True, "windows": 0}
    growth = amplitudes[-1] / max(amplitudes[0], 1e-9)
    peak = max(amplitudes)
    return {
        "amplitude_max_N": peak,
        "growth": growth,
        "stable": bool(peak < 2.0 and growth <= 1.0),
        "windows": len(amplitudes),
    }


@dataclass
class Ur10AssemblyResult:
    """Everything the session produced."""

    metrics: dict
    initial_policy: CartesianDmp
    refined_policy: CartesianDmp
    target: TargetPath
    X_WH: RigidTransform
    bore: dict
    logs: dict
    replay_logs: dict
    snapshots: list
    scenario: Ur10AssemblyScenario | None = None


def _window(times, start, end):
    return (times > start) & (times <= end)


def _contact_magnitude(logs) -> np.ndarray:
    return np.linalg.norm(logs["contact"].data(), axis=0)


def _depth(station: Ur10Station, logs, when: float) -> float:
    """Depth of E (the part's tip) below the bore's entry at ``when`` [m]."""
    times = logs["p_WT"].sample_times()
    k = int(np.clip(np.searchsorted(times, when), 0, times.size - 1))
    p_HE = station.X_WH.inverse() @ logs["p_WT"].data()[:, k]
    return float(-p_HE[2])


def run_ur10_assembly(
    scenario: Ur10AssemblyScenario | None = None, *, progress=None
) -> Ur10AssemblyResult:
    """The session: the failing attempt, the guided passes, the replay.

    The learner's gain follows the operator's button (module docstring):
    ``free_space_learning_fraction`` while the robot's progress is below
    ``button_release_progress``, ``learning_fraction`` beyond it.

    ``progress``, if given, is called every 50 ms of simulated session with
    the simulated time [s] and the estimated fraction of the guided session
    done (:class:`~kinrefine.diagrams.pass_plan.LegProgress`), e.g. a
    :class:`~kinrefine.analysis.progress.ProgressReporter`.
    """
    scenario = Ur10AssemblyScenario() if scenario is None else scenario
    dmp = fit_policy(scenario)
    station = make_ur10_station(dmp, scenario)
    run = start_run(station)
    wall_start = time.perf_counter()
    attempt = _run_autonomously(run, max_time=1.5 * dmp.tau)
    snapshots = [
        {"time": run.time, "policy": dmp, "wall": 0.0, "resynchronisations": 0.0}
    ]

    K_free = learning_gain(dmp, scenario, scenario.free_space_learning_fraction)
    K_contact = learning_gain(
        dmp, scenario, reference_stiffness=effective_contact_stiffness(station)
    )
    if not scenario.contact_learns_orientation:
        K_contact[3:] = 0.0
    nu_port = station.stack.GetOutputPort("nu")
    station.operator.TakeHold(run.operator_context, run.progress())
    watch = LegProgress(
        progress,
        station.operator.plan,
        scenario.operator.turn_pause,
        start=run.progress(),
        start_time=run.time,
    )
    session_end = attempt["end"] + scenario.max_session_time
    clock = {"pass_wall": time.perf_counter()}

    def advance(dt):
        # The paper's wrist button (free-space gain until the release
        # progress, the contact gain after it), the gain following |nu|,
        # set every gain_period_s.
        stop = run.time + dt
        while run.time < stop - 1e-9:
            nu = nu_port.Eval(run.stack_context)[0]
            K = scheduled_gain(K_free, K_contact, run.progress(), nu, scenario)
            station.stack.SetGain(run.stack_context, K)
            run.simulator.AdvanceTo(min(run.time + scenario.gain_period_s, stop))

    resyncs = station.stack.GetOutputPort("resynchronisations")

    def pass_ended():
        now = time.perf_counter()
        snapshots.append(
            {
                "time": run.time,
                "policy": station.stack.refined_policy(run.stack_context),
                "wall": now - clock["pass_wall"],
                "resynchronisations": float(resyncs.Eval(run.stack_context)[0]),
            }
        )
        clock["pass_wall"] = now

    run_pass_plan(
        advance,
        lambda: watch(run.time, run.leg()),
        station.pass_of_leg,
        keep_going=lambda: run.time < session_end,
        on_pass_end=pass_ended,
    )
    session_end = run.time
    session_wall = time.perf_counter() - wall_start
    logs = {name: logger.FindLog(run.root) for name, logger in station.loggers.items()}
    refined = station.stack.refined_policy(run.stack_context)

    times = logs["contact"].sample_times()
    contact = _contact_magnitude(logs)
    metrics = {"scenario": json.loads(json.dumps(dataclasses.asdict(scenario)))}
    metrics["contact_stiffness_N_per_m"] = effective_contact_stiffness(station)
    metrics["initial_attempt"] = {
        "tripped": attempt["tripped"],
        "stop_progress": attempt["stop_progress"],
        "depth_m": _depth(station, logs, attempt["end"]),
        "max_force_N": float(contact[_window(times, 0.0, attempt["end"])].max()),
        "duration_s": attempt["end"] - attempt["start"],
        "realtime_factor": (attempt["end"] - attempt["start"]) / attempt["wall"],
    }
    metrics["passes"] = []
    previous = attempt["end"]
    for index, snapshot in enumerate(snapshots):
        entry = policy_error(snapshot["policy"], station.target)
        if index > 0:
            window = _window(times, previous, snapshot["time"])
            duration = snapshot["time"] - previous
            entry.update(
                {
                    "max_force_N": float(contact[window].max()),
                    "duration_s": duration,
                    "realtime_factor": duration / snapshot["wall"],
                    "stability": contact_oscillation(times[window], contact[window]),
                    "resynchronisations": snapshot["resynchronisations"]
                    - snapshots[index - 1]["resynchronisations"],
                    "lateral_error_m": lateral_errors(snapshot["policy"], station),
                    "wrist_deflection_max_m": wrist_deflection(
                        logs, previous, snapshot["time"]
                    ),
                }
            )
            previous = snapshot["time"]
        if index == 0:
            entry["lateral_error_m"] = lateral_errors(snapshot["policy"], station)
        metrics["passes"].append(entry)

    replay, replay_logs = replay_policy(refined, scenario, target_for=dmp)
    metrics["final_replay"] = replay
    sim_time = session_end + replay["duration_s"]
    wall = session_wall + replay["wall_s"]
    metrics["simulation"] = {
        "simulated_time_s": sim_time,
        "wall_time_s": wall,
        "realtime_factor": sim_time / wall,
    }
    housing = station.housing
    return Ur10AssemblyResult(
        metrics=metrics,
        initial_policy=dmp,
        refined_policy=refined,
        target=station.target,
        X_WH=station.X_WH,
        bore={
            "radius": housing.radius,
            "depth": housing.depth,
            "clearance": housing.clearance,
        },
        logs=logs,
        replay_logs=replay_logs,
        snapshots=snapshots,
        scenario=scenario,
    )


LATERAL_PROGRESS = (0.7, 0.8, 0.85, 0.87, 0.88, 0.9, 0.95, 1.0)
"""Where :func:`lateral_errors` reads the policy: the hover, the descent,
the entry (0.88) and the bore."""


def lateral_errors(policy: CartesianDmp, station: Ur10Station) -> dict:
    """Horizontal distance of ``policy`` (nu = 1) to the intended path at
    the progress values of :data:`LATERAL_PROGRESS` [m], keyed "0.88" etc."""
    rollout = policy.rollout(TIME_STEP, 1.0, duration=policy.tau)
    errors = {}
    for sigma in LATERAL_PROGRESS:
        k = min(int(np.searchsorted(rollout.progress, sigma)), len(rollout.p) - 1)
        target, _ = station.target.pose(sigma)
        errors[f"{sigma:g}"] = float(np.linalg.norm((target - rollout.p[k])[:2]))
    return errors


def effective_contact_stiffness(station: Ur10Station) -> float:
    """k of the part against the housing in series with the arm at E [N/m].

    The part's and the housing's point stiffnesses in series
    (:func:`~kinrefine.models.environments.effective_normal_stiffness`),
    then in series with the arm's lateral stiffness at E at q_home
    (:func:`~kinrefine.systems.stiff_arm.tcp_compliance`, x and y mean):
    what a lateral shift of the desired path meets in the bore.  With the
    compliant wrist, the device's lateral stiffness is in series too.
    """
    arm = station.arm
    context = arm.controller_plant.CreateDefaultContext()
    compliance = tcp_compliance(
        arm.controller_plant, context, arm.controller_tool.frame_E, arm.kp
    )
    k_arm = 2.0 / (compliance[0, 0] + compliance[1, 1])
    k_contact = effective_normal_stiffness(
        station.housing.stiffness, station.housing.stiffness
    )
    k = effective_normal_stiffness(k_contact, k_arm)
    if station.compliant is not None:
        k = effective_normal_stiffness(k, station.compliant.lateral_stiffness)
    return float(k)


def wrist_deflection(logs, start: float, end: float) -> float:
    """Largest lateral deflection of the compliant wrist in (start, end] [m]
    (0 without the device)."""
    if "wrist" not in logs:
        return 0.0
    times = logs["wrist"].sample_times()
    window = _window(times, start, end)
    if not np.any(window):
        return 0.0
    xy = logs["wrist"].data()[0:2, window]
    return float(np.linalg.norm(xy, axis=0).max())


def replay_policy(
    policy: CartesianDmp,
    scenario: Ur10AssemblyScenario,
    *,
    target_for: CartesianDmp,
) -> tuple[dict, dict]:
    """Execute ``policy`` at nu_cmd = 1 on a fresh station, without operator.

    Returns the metrics (``depth_m``, ``max_force_N``, ``tripped``,
    ``success``, ``duration_s``, ``wall_s``, ``realtime_factor``,
    ``stability``) and the logs.  ``success`` is the scenario's metric:
    the guard did not trip, the depth is within ``depth_tolerance_m`` of
    ``insertion_depth_m``, the peak contact force is below
    ``force_limit_N`` and :func:`contact_oscillation` finds the contact
    stable.
    """
    quiet = dataclasses.replace(scenario, passes=[])
    station = make_ur10_station(policy, quiet, target_for=target_for)
    run = start_run(station)
    outcome = _run_autonomously(run, max_time=2.0 * policy.tau)
    logs = {name: logger.FindLog(run.root) for name, logger in station.loggers.items()}
    times = logs["contact"].sample_times()
    contact = _contact_magnitude(logs)
    depth = _depth(station, logs, outcome["end"])
    window = _window(times, outcome["start"], outcome["end"])
    max_force = float(contact[window].max()) if np.any(window) else 0.0
    stability = contact_oscillation(times[window], contact[window])
    success = (
        not outcome["tripped"]
        and abs(depth - scenario.insertion_depth_m) <= scenario.depth_tolerance_m
        and max_force < scenario.force_limit_N
        and stability["stable"]
    )
    duration = outcome["end"] - outcome["start"]
    return (
        {
            "depth_m": depth,
            "max_force_N": max_force,
            "tripped": outcome["tripped"],
            "success": bool(success),
            "duration_s": duration,
            "wall_s": outcome["wall"],
            "realtime_factor": duration / outcome["wall"],
            "stability": stability,
            "wrist_deflection_max_m": wrist_deflection(
                logs, outcome["start"], outcome["end"]
            ),
        },
        logs,
    )


def write_outputs(result: Ur10AssemblyResult, out) -> list[Path]:
    """metrics.json, the paths with the bore and the contact force under ``out``."""
    out = Path(out)
    written = [write_metrics(out / "metrics.json", result.metrics)]
    written += plot_paths(result, out / "paths")
    written += plot_forces(result, out / "forces")
    return written


def plot_paths(result: Ur10AssemblyResult, path_without_suffix) -> list[Path]:
    """Original and refined paths of E near the housing, the intended one,
    and the band the part's axis fits in (the bore's clearance about its
    axis, from the entry to the bottom): the bore's walls themselves are
    20 mm off, outside the view."""
    # Lazy: matplotlib (under the style) takes longer to import than the
    # scenario itself, and only the figures need it.
    import matplotlib.pyplot as plt

    from kinrefine.diagrams.style import DOUBLE_COLUMN_WIDTH, paper_style, save_figure

    centre = result.X_WH.translation()
    policies = pass_policies(result.initial_policy, result.snapshots)
    with paper_style():
        figure, axes = plt.subplots(
            1, 2, figsize=(DOUBLE_COLUMN_WIDTH, 3.2), layout="constrained"
        )
        for ax, i in zip(axes, (0, 1)):
            draw_policy_paths(
                ax, policies, result.target, TIME_STEP, plane=(i, 2), from_progress=0.75
            )
            draw_bore_section(
                ax,
                centre[i],
                centre[2],
                result.bore["clearance"],
                result.bore["depth"],
                "where the part's axis fits (clearance)",
            )
            ax.set_xlim(centre[i] - 0.01, centre[i] + 0.01)
            ax.set_xlabel("xyz"[i] + " of E [m]")
            ax.set_ylabel("z of E [m]")
        # Below the axes: inside, it would hide the paths' turn to the bore.
        figure.legend(
            *axes[0].get_legend_handles_labels(), loc="outside lower center", ncols=3
        )
        return save_figure(figure, path_without_suffix)


def plot_forces(result: Ur10AssemblyResult, path_without_suffix) -> list[Path]:
    """Contact force and progress over the session and the replay."""
    # Lazy: matplotlib (under the style) takes longer to import than the
    # scenario itself, and only the figures need it.
    import matplotlib.pyplot as plt

    from kinrefine.diagrams.style import DOUBLE_COLUMN_WIDTH, paper_style, save_figure

    limit = result.metrics["scenario"]["force_limit_N"]
    with paper_style():
        figure, axes = plt.subplots(
            2,
            2,
            figsize=(DOUBLE_COLUMN_WIDTH, 3.6),
            sharex="col",
            width_ratios=(3.0, 1.0),
            layout="constrained",
        )
        for column, (name, logs) in enumerate(
            (("session", result.logs), ("final replay", result.replay_logs))
        ):
            t = logs["contact"].sample_times()
            axes[0, column].plot(t, _contact_magnitude(logs), color="C1")
            axes[0, column].axhline(limit, color="k", ls=":", lw=0.8, label="limit")
            axes[0, column].set_title(name)
            axes[1, column].plot(t, logs["progress"].data()[0], label="progress")
            axes[1, column].plot(t, logs["nu"].data()[0], label="nu")
            axes[1, column].set_xlabel("time [s]")
        axes[0, 0].set_ylabel("contact |f| [N]")
        axes[1, 0].set_ylabel("[-]")
        axes[1, 0].legend(loc="upper right")
        return save_figure(figure, path_without_suffix)


__all__ = [
    "Ur10AssemblyResult",
    "Ur10AssemblyScenario",
    "Ur10Station",
    "assembly_demonstration",
    "contact_oscillation",
    "effective_contact_stiffness",
    "fit_policy",
    "housing_pose",
    "intended_path",
    "lateral_errors",
    "make_ur10_station",
    "replay_policy",
    "run_ur10_assembly",
    "scheduled_gain",
    "write_outputs",
]
