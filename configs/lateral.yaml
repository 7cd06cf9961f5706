# Beyond insertion: paper_improved's stack, the tool inserted as in the paper (7 cm along the
# shaft, 0-2 s), then the tool tip sweeps a circle of 2 cm radius at that depth, in the plane
# normal to the shaft (one turn in 6 s, from 2.5 s), while a collision pushes link 3 (5-6 s).
#
# The robot stands 10 cm further from the trocar than in the paper: in the paper's placement the
# elbow (A4) starts 4 deg from its limit, and the circle needs it beyond: A4 is set by the
# shoulder-wrist distance, which the tool's pose fixes, so no redundancy frees it (measured in
# the README, "Joint limits"). Here every joint keeps 10 deg or more.
#
# The joint limits are on: the cascade keeps them as bounds on each step's acceleration (the
# joint_limit_avoidance level is then left out); the projector cannot hold an inequality and
# has the avoidance task at level 3 instead.
name: lateral
description: >
  paper_improved's stack with joint limits; insertion, then a 2 cm circle at depth with a
  collision on link 3 during the sweep.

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
  initial_tool:               # q0 by inverse kinematics when the file loads (hqp.ik)
    tip: [0.0, 0.5, 0.1]      # at the trocar
    axis: [0.0, 0.7071, -0.7071]   # the paper's insertion direction
    seed_deg: [15.2, 31.9, 50.5, 115.9, -127.3, 49.0, 0.0]   # the paper's q0

scene:
  trocar: [0.0, 0.5, 0.1]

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
    - name: joint_limits
      type: joint_limit_avoidance
      margin_deg: 2.0
      zone_deg: 5.0
      stiffness: 200.0        # [N m/rad]
      damping_ratio: 20.0     # [1/s]: D_jj = 20 M_jj
    - name: posture
      type: joint_compliance
      stiffness: 100.0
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
