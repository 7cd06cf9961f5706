# Beyond the paper: the same robot, trajectory (minimum jerk, 0-2 s) and collision window as
# paper.yaml, with three changes, each measured in the README ("Going beyond the paper"):
#  1. the surgical priority order: the RCM (the patient) above the tool tip;
#  2. the 2-D RCM (smooth at D = 0; the scalar form lets lower levels push the shaft
#     tangentially, where it does not see them);
#  3. the external joint torque is kept out of the RCM and the tool tip: a momentum observer
#     (K_O = 200 1/s) estimates it from q̇, the model and the commanded torque, as a real robot
#     can, so the collision (and the model's own errors) act on the posture only;
#  4. the joints' viscous friction is compensated (the controller knows b = 0.5 N m s/rad);
# and the tool-tip stiffness at the iiwa's own Cartesian-impedance limit (5000 N/m), with the
# damping chosen for the heavy pivoting direction of the tip in the RCM's null space
# (Lambda ~ 140 kg: damping ratio ~0.9 there).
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
    observer_gain: 200.0      # [1/s]
    estimator: observer       # the momentum observer: q̇, the model and the commanded torque
  stack:
    - name: rcm
      type: rcm
      formulation: vector
      stiffness: 500.0        # K_R [N/m], the paper's
      damping: 50.0           # D_R [N s/m], the paper's
    - name: tool_tip
      type: cartesian_impedance
      frame: tool_tip
      stiffness: 5000.0       # [N/m], the iiwa's Cartesian impedance limit
      damping: 1500.0         # [N s/m]
      reference:
        type: min_jerk_line
        start: [0.0, 0.5, 0.1]
        goal: [0.0, 0.55, 0.05]
        t_start: 0.0
        t_end: 2.0
    - name: posture
      type: joint_compliance
      stiffness: 100.0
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
