# yaml-language-server: $schema=scenario.schema.json
# panda_rcm's stack on a Franka arm through libfranka (`hqp drive`), and on hqp's own plant
# (`hqp run`) for comparison: the same set-up, gains and insertion, then a lateral motion of
# the tip at depth (2 cm across the shaft and back) with the RCM held at the trocar.
#
# What differs from panda_rcm.yaml is the arm's model, which the controller must share with the
# arm it drives (README, "Running on a Franka"): the Panda's reflected rotor inertia, about
# 0.2 kg m^2 a joint (the Menagerie's Panda and franka-sim's arm carry that order), its viscous
# and dry joint friction. franka-sim, the simulator the tests drive, is given this file's robot
# (hqp.arms.export: the MJCF with the armature and friction, the URDF for libfranka's model).
# No collision event: franka-sim has no obstacle to press on the arm.
name: panda_franka
description: >
  panda_rcm's stack on a Franka through libfranka (hqp drive) or on hqp's plant (hqp run):
  insertion 7 cm along the shaft, then the tip 2 cm across it and back.

robot:
  model: panda
  tool:
    length: 0.2
    radius: 0.004
  armature: 0.2               # [kg m^2] the arm's rotor inertia, as the arm it drives has it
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
  qp:
    engine: active_set        # a real arm's 1 kHz budget at any state: the bounded engine
                              # (README, "Cascaded QP"; bench/README.md, "The QP engines")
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
        type: sequence
        segments:
          - type: min_jerk_line   # 7.07 cm along the shaft, as in the paper
            start: [0.5, 0.0, 0.15]
            goal: [0.46464466094067265, 0.0, 0.08876914233576774]
            t_start: 0.0
            t_end: 2.0
          - type: min_jerk_line   # 2 cm across the shaft (the RCM pivots the tool)
            start: [0.46464466094067265, 0.0, 0.08876914233576774]
            goal: [0.46464466094067265, 0.02, 0.08876914233576774]
            t_start: 3.0
            t_end: 5.0
          - type: min_jerk_line   # and back
            start: [0.46464466094067265, 0.02, 0.08876914233576774]
            goal: [0.46464466094067265, 0.0, 0.08876914233576774]
            t_start: 6.0
            t_end: 8.0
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
  duration: 10.0
  timestep: 0.00025
  control_period: 0.001
  integrator: implicitfast
  plant:
    coulomb_friction: 0.2     # [N m] the joints' dry friction (in the plant only)
