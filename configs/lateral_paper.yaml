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
# The lowest level is lateral.yaml's posture spring: with the redundancy task there instead
# (tasks/redundancy.py) the cascade's tip error grew to 1.9-2.9 mm and A5 came within 3-10 deg
# of its limit (the task's measures push the self-motion towards A5's end here).
name: lateral_paper
description: >
  lateral.yaml's stack from paper.yaml's placement and posture; insertion, then 4 cm sideways
  at depth and back, with a collision on link 3 during the motion.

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
    - name: posture
      type: joint_compliance
      # as paper_improved: the roll (A7, Lambda 0.0104 kg m^2) critically damped by d_j = 30:
      # K_A7 <= 30^2 x 0.0104 / 4 = 2.35 (100 leaves it no phase margin at 3.5 ms)
      stiffness: [100.0, 100.0, 100.0, 100.0, 100.0, 100.0, 2.3]   # [N m/rad] (A7 was 100)
      damping_ratio: 30.0
      reference:
        type: latch
        t_latch: 2.7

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
