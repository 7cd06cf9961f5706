# Torque limits that bind: a derated arm and a heavier collision, with the surgical priority
# order (the RCM, i.e. the patient, above the tool tip). Compare the solvers with
#   hqp compare configs/torque_limited.yaml
# Why it is realistic: a collaborative arm near people is run with joint-torque limits set far
# below the drives' capacity in its safety configuration, so that no joint can push hard; here
# about 11-17 % of the data sheet (A2 20 N m against 176), with the gravity torque at q0 still
# inside them (A2 11.4, A4 16.7 N m). The collision is a person leaning on the elbow: k_e =
# 100 N m/rad pressed 3 cm in, three times the paper's.
name: torque_limited
description: >
  paper_improved with derated joint-torque limits and a heavier collision on link 3: the limits
  bind during the contact; the cascade keeps the RCM, the clipped projector does not.

robot:
  model: iiwa7
  base:
    position: [0.0, 0.0, -0.34]
    rpy_deg: [0.0, 0.0, 180.0]
  tool:
    length: 0.1742
    radius: 0.004
  armature: 0.01
  joint_damping: 0.5
  torque_limits:
    per_joint: [30.0, 20.0, 12.0, 20.0, 5.0, 5.0, 5.0]   # [N m]
  q0_deg: [15.2, 31.9, 50.5, 115.9, -127.3, 49.0, 0.0]

scene:
  trocar: [0.0, 0.5, 0.1]

controller:
  solver: cascade_qp
  compensation:
    gravity: true
    coriolis: true
    joint_damping: 0.5
  external_torque:
    compensate_levels: 2
    observer_gain: 200.0
    estimator: observer
  stack:
    - name: rcm
      type: rcm
      formulation: vector
      stiffness: 500.0
      damping: 50.0
    - name: tool_tip
      type: cartesian_impedance
      frame: tool_tip
      stiffness: 5000.0
      damping: 1500.0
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
    name: elbow_push
    link: link_3
    t_start: 3.0
    t_end: 4.0
    stiffness: 100.0
    depth: 0.03
