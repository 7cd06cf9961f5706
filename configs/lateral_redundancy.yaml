# yaml-language-server: $schema=scenario.schema.json
# lateral.yaml (see there for the motion, the placement and the tuning) with the redundancy
# task (tasks/redundancy.py) as the lowest level in place of its posture spring: the self-motion
# that the RCM and the tool tip leave free is pushed along the gradient of the arm's log
# manipulability and of a joint-limit potential, and damped. It is what lets the lateral motion
# start from any elbow posture: over 200 runs of `hqp sweep ... --elbow` (the starting elbow
# uniform along the self-motion, the trocar within 3 cm, the sweep's other variations) the
# cascade kept D <= 1 mm and every joint in range and within its speed in all 200 runs, against
# 95.5 % with the posture spring, whose failures all start near the wrist's singular end of the
# self-motion (docs/howto/sweeps.md). Its gradient acts from 2.5 s, after the insertion:
# from 0 it made the insertion's tip error 2.4 mm (0.83 mm as here); at the trocar the RCM's
# rows protect nothing of their own.
#
# k_w = 10 N m, clipped at 30 N m a joint: with k_w = 1 (clipped at 10 N m) the gradient was
# too weak to keep A6 from the wrist's singularity (A6 = 0, where A5 and A7 align); the circle
# then spun A5 past its velocity limit in 14 of 200 projector runs (19 lost in all), and the
# cascade lost 2 (D beyond 1 mm).
#
# Both solvers keep the joint limits: the projector by saturation (joint_limits.projector), the
# cascade in every level's QP, so both run the same three levels. With a joint_limit_avoidance
# task below the tip in its place the projector lost 10 of the 200 runs: 7 speed overruns (A5 in
# five, A3 in two: the task knows no velocity limit), 2 runs with A4 0.8 deg beyond its range in a
# collision (the tool's pose fixes A4: its row is dropped) and 1 with A5 beyond its range at the
# shoulder's singularity. Saturated, it loses none (docs/concepts/constraints.md).
name: lateral_redundancy
description: >
  lateral.yaml with the redundancy task as its lowest level in place of the posture spring:
  the self-motion steered away from the elbow's singularity and the joint limits, which both
  solvers keep (the projector by saturation).

robot:
  model: iiwa7
  base:
    position: [0.0, -0.1, -0.34]   # 10 cm further from the trocar than the paper's (see above)
    rpy_deg: [0.0, 0.0, 180.0]
  tool:
    length: 0.1742
    radius: 0.004
  armature: 0.01              # the same robot as paper.yaml (see there)
  joint_damping: 0.5
  initial_tool:               # q0 by inverse kinematics when the file loads (hqp.config.ik)
    tip: [0.0, 0.5, 0.1]      # at the trocar
    axis: [0.0, 0.7071, -0.7071]   # the paper's insertion direction
    seed_deg: [-29.7, 56.4, 75.4, 100.7, -91.5, 65.8, 0.0]   # the elbow posture (see above)
  payload: {mass: 1.0, com: [0.0, 0.0, 0.05]}   # [kg], [m]: instrument and drive on the flange

scene:
  trocar: [0.0, 0.5, 0.1]

controller:
  solver: cascade_qp
  qp:
    objective: task           # a level under active limits keeps its task's acceleration first
  joint_limits:
    position_margin_deg: 2.0
    velocity_margin: 0.1
    deceleration_deg_s2: 500.0
    projector: saturation     # the projector holds a joint at its bounds, as a level above all
  compensation:
    gravity: true
    coriolis: true
    joint_damping: 0.5        # the joints' viscous friction, identified and compensated
  external_torque:
    compensate_levels: 2      # keep tau_ext out of the RCM and the tool tip
    observer_gain: 500.0      # [1/s] (unchanged): twice the loops' fastest crossover, 2 x
                              # 224 -> 500 (paper_improved.yaml; studies/latency.py)
    estimator: observer       # the momentum observer: q̇, the model and the applied torque
    observer_torque: reported # the torque the drives report having applied (FRI)
  stack:
    - name: rcm
      type: rcm
      formulation: vector
      # Lambda 0.49-1.35 kg (0.8 / 1.2 kg payload): D_R <= 224 x 0.494 = 111 -> 110; K_R <=
      # 110^2 / (4 x 1.35) = 2240 (zeta = 1 in the heaviest direction)
      stiffness: 2200.0       # K_R [N/m] (was 500, the paper's)
      damping: 110.0          # D_R [N s/m] (was 50, the paper's)
    - name: tool_tip
      type: cartesian_impedance
      frame: tool_tip
      stiffness: 5000.0       # [N/m], the iiwa's Cartesian impedance limit
      # across the shaft critically damped where the insertion's lateral error peaks (1.14 s,
      # Lambda 340 kg): 2 sqrt(5000 x 340) = 2606 -> 2650. Along it (Lambda 4.8-6.1 kg) what
      # the rate bound leaves: the circle tilts the shaft up to 16 deg from the insertion's
      # direction a, so part of the lateral damping acts along it; D = 550 a a^T + 2650 (I -
      # a a^T) keeps the largest rate over the run at 224 rad/s (1500 alone: 310 rad/s).
      damping: [[2650.0, 0.0, 0.0], [0.0, 1600.0, 1050.0], [0.0, 1050.0, 1600.0]]   # [N s/m]
      reference:
        type: sequence
        segments:
          - type: min_jerk_line       # the paper's insertion, 7.07 cm along the shaft
            start: [0.0, 0.5, 0.1]
            goal: [0.0, 0.55, 0.05]
            t_start: 0.0
            t_end: 2.0
          - type: circle              # starts at the insertion's goal (centre + radius * e1)
            centre: [-0.02, 0.55, 0.05]
            radius: 0.02
            normal: [0.0, 0.7071, -0.7071]   # the shaft's axis at the target
            period: 6.0
            t_start: 2.5
            t_end: 8.5
            ramp: 0.5
    - name: redundancy
      type: redundancy        # tasks/redundancy.py: the gradients of log w and of the limits
      manipulability_gain: 10.0   # k_w [N m] per unit of grad log w [1/rad] (see above)
      limit_gain: 10.0            # k_l [N m] at the margin
      margin_deg: 2.0
      zone_deg: 20.0
      max_torque: 30.0            # [N m] per joint (see above)
      damping_ratio: 30.0         # d_j [1/s]: D = 30 M, as lateral.yaml's posture
      t_start: 2.5                # [s] after the insertion (tasks/redundancy.py), as the
      ramp: 0.5                   # posture's latch at 2.7 s; on over 0.5 s

simulation:
  duration: 9.5
  timestep: 0.00025
  control_period: 0.001
  integrator: implicitfast

events:
  - type: collision
    name: link3_contact
    link: link_3
    t_start: 5.0
    t_end: 6.0
    stiffness: 30.0
