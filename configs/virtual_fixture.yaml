# A virtual fixture: a tissue plane 3 mm beyond the paper's insertion target, normal to the
# shaft, and a tool-tip reference that overshoots it by 5 mm (as a surgeon's hand would) before
# it comes back to the target. The fixture sits above the tool tip in the hierarchy: the tip
# follows its reference everywhere the plane allows, and stops on the plane where it does not.
#
# The cascade keeps the plane as an inequality level (the least torque that holds the bound
# ḧ ≥ −ω² h − 2ω ḣ on the tip's height over the plane, whose rows then bind the levels below);
# the projector runs it as an equality task while the tip is within 2 mm of the plane (see
# tasks/fixtures.py). `hqp compare configs/virtual_fixture.yaml` shows both.
name: virtual_fixture
description: >
  RCM (2-D) > tissue plane (inequality) > tool-tip impedance > joint compliance; an insertion
  whose reference overshoots the plane by 5 mm, then returns.

robot:
  model: iiwa7
  base:
    position: [0.0, -0.1, -0.34]   # as lateral.yaml: 10 cm further from the trocar
    rpy_deg: [0.0, 0.0, 180.0]
  tool:
    length: 0.1742
    radius: 0.004
  armature: 0.01
  joint_damping: 0.5
  initial_tool:
    tip: [0.0, 0.5, 0.1]
    axis: [0.0, 0.7071, -0.7071]
    seed_deg: [15.2, 31.9, 50.5, 115.9, -127.3, 49.0, 0.0]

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
  joint_limits:
    position_margin_deg: 2.0
    velocity_margin: 0.1
    deceleration_deg_s2: 500.0
  stack:
    - name: rcm
      type: rcm
      formulation: vector
      stiffness: 500.0
      damping: 50.0
    - name: tissue
      type: plane_fixture
      frame: tool_tip
      # 3 mm beyond the insertion target [0, 0.55, 0.05] along the shaft (0, 0.7071, -0.7071)
      point: [0.0, 0.552121, 0.047879]
      normal: [0.0, -0.7071, 0.7071]   # the tip stays on the trocar's side
      bandwidth: 20.0
      activation_margin: 0.002
      hysteresis: 0.0005        # it lets go 2.5 mm above the plane (the target is at 3 mm)
    - name: tool_tip
      type: cartesian_impedance
      frame: tool_tip
      stiffness: 5000.0
      damping: 1500.0
      reference:
        type: min_jerk_waypoints
        points:                            # along the shaft from the trocar
          - [0.0, 0.5, 0.1]                # 0 mm
          - [0.0, 0.555657, 0.044343]      # 80 mm: 5 mm beyond the plane
          - [0.0, 0.55, 0.05]              # 70.7 mm: the target
        times: [0.0, 2.0, 3.5]
    - name: posture
      type: joint_compliance
      stiffness: 100.0
      damping_ratio: 30.0
      reference:
        type: latch
        t_latch: 2.7

simulation:
  duration: 5.0
  timestep: 0.00025
  control_period: 0.001
  integrator: implicitfast
