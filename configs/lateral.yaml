# yaml-language-server: $schema=scenario.schema.json
# Beyond insertion: paper_improved's stack, the tool inserted as in the paper (7 cm along the
# shaft, 0-2 s), then the tool tip sweeps a circle of 2 cm radius at that depth, in the plane
# normal to the shaft (one turn in 6 s, from 2.5 s), while a collision pushes link 3 (5-6 s).
#
# The robot stands 10 cm further from the trocar than in the paper: in the paper's placement the
# elbow (A4) starts 4 deg from its limit, and the circle needs it beyond: A4 is set by the
# shoulder-wrist distance, which the tool's pose fixes, so no redundancy frees it (measured in
# the README, "Joint limits"). Here every joint keeps 10 deg or more.
#
# The elbow: at a given tool pose the arm keeps one self-motion (the elbow swinging about the
# shoulder-wrist line; A7, the tool's roll, is the other freedom), and along it the wrist angle
# A6 runs from 26 to 120 deg (studies/lateral.py, "self_motion"). The paper's posture has A6
# near 30 deg: the circle then tilts the shaft onto the forearm's axis (A6 = 0, where A5 and A7
# align), A5 must spin at its velocity limit and the RCM gives way (swept: D <= 1 mm in 56 % of
# the runs). The seed below is the middle of the stretch where every joint keeps its largest
# margin (19 deg, A4's, which the tool pose fixes), with A6 near 66 deg.
#
# The joint limits are on: the cascade keeps them as bounds on each step's acceleration (the
# joint_limit_avoidance level is then left out); the projector cannot hold an inequality and
# has the avoidance task at level 3 instead. Where they bind, the cascade's levels minimise
# their task's own acceleration error (qp.objective: task) so that the RCM keeps what the tip
# and the posture give up. The momentum observer runs at 500 /s (its discrete pole at 0.5 per
# 1 ms tick), faster than paper_improved's 200 /s was before the retuning, because a collision
# on link 5, next to the wrist, reaches the RCM within the observer's lag (README, "Robustness
# sweep"); the retuning's rule gives paper_improved the same gain.
#
# Retuned for a real arm's fieldbus as paper_improved.yaml (see there for the rule; numbers from
# studies/latency.py): 3 ms command latency, 1 % packet loss in bursts of up to 3, Coulomb
# friction 1 N m per joint, the payload 20 % off; w_max = 224 rad/s, zeta >= 1.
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
