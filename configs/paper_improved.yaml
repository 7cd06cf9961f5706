# yaml-language-server: $schema=scenario.schema.json
# Beyond the paper: the same robot, trajectory (minimum jerk, 0-2 s) and collision window as
# paper.yaml, with three changes, each measured in the README ("Going beyond the paper"):
#  1. the surgical priority order: the RCM (the patient) above the tool tip;
#  2. the 2-D RCM (smooth at D = 0; the scalar form lets lower levels push the shaft
#     tangentially, where it does not see them);
#  3. the external joint torque is kept out of the RCM and the tool tip: a momentum observer
#     estimates it from q̇, the model and the torque the drives report having applied, as a
#     real robot can, so the collision (and the model's own errors) act on the posture only;
#  4. the joints' viscous friction is compensated (the controller knows b = 0.5 N m s/rad);
# and the tool-tip stiffness at the iiwa's own Cartesian-impedance limit (5000 N/m).
#
# Retuned for a real arm's fieldbus (studies/latency.py, its numbers in
# studies/latency.json): 3 ms command latency, 1 % of the packets lost in bursts of up to 3,
# Coulomb friction 1 N m per joint, the payload 20 % off. The rule: a velocity loop with
# crossover w_c whose torque acts T late keeps the phase margin 90 deg - w_c T; with T = 3 ms +
# half the 1 ms hold = 3.5 ms and a margin of 45 deg (which also leaves 3.5 ms of delay margin,
# more than a burst of 3 lost packets adds), w_c <= w_max = 224 rad/s. A level's damping D has
# the crossover D / Lambda in each direction, so D <= w_max Lambda_min (the plant 20 % lighter);
# its stiffness keeps the damping ratio D / (2 sqrt(K Lambda)) >= 1 where it is lowest (the
# heaviest direction, the plant 20 % heavier). Lambda: each level's task-space inertia in the
# null space of the levels above, sampled every 20 ms along the nominal run.
name: paper_improved
description: >
  RCM (2-D) > tool-tip impedance > joint compliance, external torque kept out of the top two
  levels; paper's trajectory and collision.

robot:
  model: iiwa7
  base:
    position: [0.0, 0.0, -0.34]
    rpy_deg: [0.0, 0.0, 180.0]
  tool:
    length: 0.1742
    radius: 0.004
  armature: 0.01              # the same robot as paper.yaml (see there)
  joint_damping: 0.5
  q0_deg: [15.2, 31.9, 50.5, 115.9, -127.3, 49.0, 0.0]
  payload: {mass: 1.0, com: [0.0, 0.0, 0.05]}   # [kg], [m]: an instrument and its drive unit
                              # on the flange, known to the controller; its inertia is in every
                              # Lambda below (the RCM's smallest is 0.21 kg without it)

scene:
  trocar: [0.0, 0.5, 0.1]

controller:
  solver: projector
  compensation:
    gravity: true
    coriolis: true
    joint_damping: 0.5        # the joints' viscous friction, identified and compensated
  external_torque:
    compensate_levels: 2      # keep tau_ext out of the RCM and the tool tip
    observer_gain: 500.0      # [1/s] (was 200): integrating the torque the drives report, the
                              # observer has no latency inside its loop. Its bandwidth is twice
                              # the fastest loop it serves, 2 w_max = 448 -> 500: faster only
                              # passes more velocity noise (its estimate differentiates M q̇).
                              # Under the condition D max 0.78 mm at 200, 0.46 at 500, 0.35 at
                              # 1000; with the sweep's noise added 0.56 at 500, 1.00 at 1000
    estimator: observer       # the momentum observer: q̇, the model and the applied torque
    observer_torque: reported # the torque FRI reports having applied (a late or lost command
                              # is then no external torque to the observer)
  stack:
    - name: rcm
      type: rcm
      formulation: vector
      # Lambda 0.50-1.58 kg (0.8 / 1.2 kg payload). D_R <= 224 x 0.495 = 111; K_R <= D_R^2 /
      # (4 x 1.58) = 1910 (zeta = 1 in the heaviest direction). The stiffest RCM the latency
      # allows: its error under an unmodelled force (dry friction, payload) is F / K_R.
      stiffness: 1900.0       # K_R [N/m] (was 500, the paper's)
      damping: 110.0          # D_R [N s/m] (was 50, the paper's)
    - name: tool_tip
      type: cartesian_impedance
      frame: tool_tip
      stiffness: 5000.0       # [N/m], the iiwa's Cartesian impedance limit
      # Lambda along the shaft 6.5-7.9 kg: D <= 224 x 6.54 = 1467 -> 1450 (was 1500: 229 rad/s).
      # Across it (pivoting about the trocar) 59 kg at depth to 5.7e5 near the trocar: damped
      # critically where the insertion's lateral error peaks (1.10 s, Lambda 322 kg):
      # 2 sqrt(5000 x 322) = 2539 -> 2550. D = 1450 a a^T + 2550 (I - a a^T), a = the
      # insertion's direction (0, 0.7071, -0.7071); its largest rate over the run: 222 rad/s.
      damping: [[2550.0, 0.0, 0.0], [0.0, 2000.0, 550.0], [0.0, 550.0, 2000.0]]   # [N s/m]
      reference:
        type: min_jerk_line
        start: [0.0, 0.5, 0.1]
        goal: [0.0, 0.55, 0.05]
        t_start: 0.0
        t_end: 2.0
    - name: posture
      type: joint_compliance
      # D_j = d_j M: every direction's rate is d_j = 30 1/s. Its lightest direction is the
      # tool's roll (A7 alone, Lambda 0.0104 kg m^2): with 100 N m/rad there zeta = 0.15 and
      # the 3.5 ms delay leaves no phase margin (-3 deg; the roll grows until the controller
      # stops at 20.5 s with 3 ms latency alone). zeta = d_j sqrt(Lambda / K) / 2 >= 1 gives
      # K_A7 <= 30^2 x 0.0104 / 4 = 2.35. A1-A6 keep the paper's 100: the elbow's compliance
      # in the collision; its direction (Lambda 0.21-0.75 once latched) crosses over at 33
      # rad/s, where the delay costs 7 deg (phase margin 60 deg; zeta 0.72, the paper's).
      stiffness: [100.0, 100.0, 100.0, 100.0, 100.0, 100.0, 2.3]   # [N m/rad] (A7 was 100)
      damping_ratio: 30.0
      reference:
        type: latch
        t_latch: 2.7

simulation:
  duration: 6.0
  timestep: 0.00025
  control_period: 0.001
  integrator: implicitfast

events:
  - type: collision
    name: link3_contact
    link: link_3
    t_start: 3.0
    t_end: 4.0
    stiffness: 30.0
