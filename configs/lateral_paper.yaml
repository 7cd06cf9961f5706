# yaml-language-server: $schema=scenario.schema.json
# lateral.yaml's stack from the paper's placement and posture (paper.yaml's base and q0): the
# tool inserted as in the paper (7 cm along the shaft, 0-2 s), then the tool tip moves 4 cm
# sideways at that depth and back (2.5-5.5 s, 6-9 s), while a collision pushes link 3 (5-6 s).
#
# Not lateral.yaml's circle: in this placement the tool's pose fixes the elbow A4 (through the
# shoulder-wrist distance, whatever the self-motion), and the circle needs |A4| up to 124 deg
# against its 120 deg limit; the sideways line keeps it within 112-115.4 deg (README, "Joint
# limits"). A4 starts 2.1 deg outside the cascade's 2 deg margin, inside the projector's
# avoidance zone: the levels above fix it, so its avoidance row is dropped (hqp check says so;
# min_independence) instead of pushing the tool's roll (A7 reached 1.5 times its velocity limit).
#
# The lowest level is the redundancy task (tasks/redundancy.py) in place of lateral.yaml's
# posture spring, from 2.5 s (after the insertion). With lateral.yaml's gains (k_w = 1) the
# self-motion drifted until A5 was 8 deg from its limit, and the collision on link 3 then took D
# to 0.75 mm under the real-arm condition (0.46 mm with the spring); k_w = 5 keeps A5 13 deg
# away and D at 0.45 mm (the worst of 6 runs under the condition, k_w = 3, 5, 6, 8: 0.57,
# 0.45, 0.46, 0.50 mm).
name: lateral_paper
description: >
  lateral.yaml's stack from paper.yaml's placement and posture, the redundancy task as its
  lowest level; insertion, then 4 cm sideways at depth and back, with a collision on link 3.

robot:
  model: iiwa7
  base:
    position: [0.0, 0.0, -0.34]    # paper.yaml's
    rpy_deg: [0.0, 0.0, 180.0]
  tool:
    length: 0.1742
    radius: 0.004
  armature: 0.01              # the same robot as paper.yaml (see there)
  joint_damping: 0.5
  q0_deg: [15.2, 31.9, 50.5, 115.9, -127.3, 49.0, 0.0]   # paper.yaml's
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
      # the rate bound leaves: lateral.yaml's circle tilts the shaft up to 16 deg from the insertion's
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
          - type: min_jerk_line       # 4 cm sideways at the insertion's depth (see above)
            start: [0.0, 0.55, 0.05]
            goal: [0.04, 0.55, 0.05]
            t_start: 2.5
            t_end: 5.5
          - type: min_jerk_line       # and back
            start: [0.04, 0.55, 0.05]
            goal: [0.0, 0.55, 0.05]
            t_start: 6.0
            t_end: 9.0
    - name: joint_limits
      type: joint_limit_avoidance
      margin_deg: 2.0
      zone_deg: 5.0
      stiffness: 200.0        # [N m/rad]
      damping_ratio: 20.0     # [1/s]: D_jj = 20 M_jj
    - name: redundancy
      type: redundancy        # tasks/redundancy.py: the gradients of log w and of the limits
      manipulability_gain: 5.0    # k_w [N m] per unit of grad log w [1/rad] (see above)
      limit_gain: 10.0            # k_l [N m] at the margin
      margin_deg: 2.0
      zone_deg: 20.0
      max_torque: 10.0            # [N m] per joint
      damping_ratio: 30.0         # d_j [1/s]: D = 30 M, as lateral.yaml's posture
      t_start: 2.5                # [s] after the insertion, as lateral_redundancy.yaml
      ramp: 0.5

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
