# yaml-language-server: $schema=scenario.schema.json
# paper_improved's stack on a Franka Emika Panda (robots/panda/): the RCM (2-D) above the tool
# tip above the joint compliance, the external torque kept out of the top two levels by the
# momentum observer, the joints' limits kept by the cascade, the joints' friction compensated.
#
# The set-up: the Panda on the table at the world origin, a trocar 0.5 m in front of it at
# 0.15 m height, a 0.2 m tool whose shaft points down and back toward the robot (30 deg from the
# vertical), the arm in a forward-leaning "ready" posture (every joint 67 deg or more from its
# limits over the run). The paper's trajectory: the tip from the trocar 7.07 cm along the shaft
# (minimum jerk, 0-2 s), the posture latched at 2.7 s, a collision on link 3 from 3 s to 4 s
# with the paper's k_e = 30 N m/rad.
#
# The gains are paper_improved's, scaled so that each level keeps its natural frequency
# sqrt(K / Lambda) and damping ratio D / (2 sqrt(K Lambda)) on the Panda: each K and D times the
# ratio of that level's task-space inertia at the insertion depth (the geometric mean of its
# eigenvalues, in the null space of the levels above), Panda over iiwa: RCM x1.24, tool tip
# x0.79, posture x0.60 (studies/panda.py computes them; README, "A second robot").
# d_j stays 30 1/s: D_j = d_j M scales with the inertia already.
#
# Retuned for a real arm's fieldbus as paper_improved.yaml (see there for the rule; numbers from
# studies/latency.py): 3 ms command latency, 1 % packet loss in bursts of up to 3, Coulomb
# friction 1 N m per joint, the payload 20 % off; w_max = 224 rad/s, zeta >= 1. The Lambda are
# the Panda's own along this run, with the payload.
name: panda_rcm
description: >
  paper_improved's stack (RCM > tool tip > joint compliance, observer, joint limits) on a Franka
  Panda; insertion 7 cm along the shaft and a collision on link 3.

robot:
  model: panda
  tool:
    length: 0.2
    radius: 0.004
  armature: 0.01              # as in paper_improved (README, "Reproducing the paper")
  joint_damping: 0.5          # [N m s/rad] the plant's viscous joint friction, as there
  initial_tool:               # q0 by inverse kinematics when the file loads (hqp.config.ik)
    tip: [0.5, 0.0, 0.15]     # at the trocar
    axis: [-0.5, 0.0, -0.8660254037844386]   # down and back toward the robot, 30 deg off vertical
    seed_deg: [0.0, 25.0, 0.0, -97.0, 0.0, 90.0, 45.0]
  payload: {mass: 1.0, com: [0.0, 0.0, 0.05]}   # [kg], [m]: instrument and drive on the flange

scene:
  trocar: [0.5, 0.0, 0.15]

controller:
  solver: cascade_qp
  joint_limits:
    position_margin_deg: 2.0
    velocity_margin: 0.1
    deceleration_deg_s2: 500.0
  compensation:
    gravity: true
    coriolis: true
    joint_damping: 0.5        # the joints' viscous friction, identified and compensated
  external_torque:
    compensate_levels: 2      # keep tau_ext out of the RCM and the tool tip
    observer_gain: 500.0      # [1/s] (was 200): twice the loops' fastest crossover, 2 x 224 ->
                              # 500 (paper_improved.yaml; studies/latency.py)
    estimator: observer
    observer_torque: reported # the torque libfranka reports having applied
  stack:
    - name: rcm
      type: rcm
      formulation: vector
      # Lambda 0.59-1.27 kg (0.8 / 1.2 kg payload): D_R <= 224 x 0.594 = 133 -> 130; K_R <=
      # 130^2 / (4 x 1.27) = 3319 (zeta = 1 in the heaviest direction)
      stiffness: 3300.0       # K_R [N/m] (was 620: paper_improved's 500 x 1.24)
      damping: 130.0          # D_R [N s/m] (was 62: 50 x 1.24)
    - name: tool_tip
      type: cartesian_impedance
      frame: tool_tip
      stiffness: 3900.0       # [N/m]: 5000 x 0.79
      # along the shaft Lambda 4.9-5.0 kg: D <= 224 x 4.89 = 1098 -> 1090 (was 1180: 241
      # rad/s); across it critically damped where the insertion's lateral error peaks (1.08 s,
      # 460 kg): 2 sqrt(3900 x 460) = 2679 -> 2700. D = 1090 a a^T + 2700 (I - a a^T), a =
      # (-0.5, 0, -0.866), the insertion's direction
      damping: [[2297.5, 0.0, -697.2], [0.0, 2700.0, 0.0], [-697.2, 0.0, 1492.5]]   # [N s/m]
      reference:
        type: min_jerk_line   # 7.07 cm along the shaft, as in the paper
        start: [0.5, 0.0, 0.15]
        goal: [0.46464466094067265, 0.0, 0.08876914233576774]
        t_start: 0.0
        t_end: 2.0
    - name: posture
      type: joint_compliance
      # K_j 100 x 0.60 on A1-A6; the roll (A7, Lambda 0.0149 kg m^2) critically damped by
      # d_j = 30: K_A7 <= 30^2 x 0.0149 / 4 = 3.36 (60 leaves it 13 deg of phase margin)
      stiffness: [60.0, 60.0, 60.0, 60.0, 60.0, 60.0, 3.3]   # [N m/rad] (A7 was 60)
      damping_ratio: 30.0     # d_j [1/s], paper_improved's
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
    link: link3
    t_start: 3.0
    t_end: 4.0
    stiffness: 30.0
