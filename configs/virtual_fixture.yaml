# yaml-language-server: $schema=scenario.schema.json
# A virtual fixture: a tissue plane 3 mm beyond the paper's insertion target, normal to the
# shaft, and a tool-tip reference that overshoots it by 5 mm (as a surgeon's hand would) before
# it comes back to the target. The fixture sits above the tool tip in the hierarchy: the tip
# follows its reference everywhere the plane allows, and stops on the plane where it does not.
#
# The cascade keeps the plane as an inequality level (the least torque that holds the bound
# ḧ ≥ −ω² h − 2ω ḣ on the tip's height over the plane, whose rows then bind the levels below);
# the projector runs it as an equality task while the tip is within 2 mm of the plane (see
# tasks/fixtures.py). `hqp compare configs/virtual_fixture.yaml` shows both.
#
# Retuned for a real arm's fieldbus as paper_improved.yaml (see there for the rule; numbers from
# studies/latency.py): 3 ms command latency, 1 % packet loss in bursts of up to 3, Coulomb
# friction 1 N m per joint, the payload 20 % off; w_max = 224 rad/s, zeta >= 1. The fixture's
# own bound (bandwidth 20 rad/s: rate 2 w = 40 rad/s) is far below w_max and stays.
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
  payload: {mass: 1.0, com: [0.0, 0.0, 0.05]}   # [kg], [m]: instrument and drive on the flange

scene:
  trocar: [0.0, 0.5, 0.1]

controller:
  solver: cascade_qp
  compensation:
    gravity: true
    coriolis: true
    joint_damping: 0.5
  external_torque:
    compensate_levels: 3      # (was 2) the RCM, the tissue plane and the tool tip: in the cascade
                              # the plane, an inequality level, adds no equality rows, so 2 kept
                              # tau_ext out of the RCM alone and the joints' dry friction held
                              # the tip 3 mm behind its reference in the insertion
    observer_gain: 500.0      # [1/s] (was 200): twice the loops' fastest crossover, 2 x 224 ->
                              # 500 (paper_improved.yaml; studies/latency.py)
    estimator: observer
    observer_torque: reported # the torque the drives report having applied (FRI)
  joint_limits:
    position_margin_deg: 2.0
    velocity_margin: 0.1
    deceleration_deg_s2: 500.0
  stack:
    - name: rcm
      type: rcm
      formulation: vector
      # Lambda 0.50-1.69 kg (0.8 / 1.2 kg payload): D_R <= 224 x 0.496 = 111 -> 110; K_R <=
      # 110^2 / (4 x 1.69) = 1786 (zeta = 1 in the heaviest direction)
      stiffness: 1750.0       # K_R [N/m] (was 500)
      damping: 110.0          # D_R [N s/m] (was 50)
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
      stiffness: 5000.0       # [N/m], the iiwa's Cartesian impedance limit
      # along the shaft (Lambda 7.6-9.0 kg) 1500 is within the bound (224 x 7.56 = 1697) and
      # stays; across it zeta = 1.25 where the insertion's lateral error peaks (1.03 s, 298 kg):
      # 2 x 1.25 sqrt(5000 x 298) = 3054 -> 3050 (was 2450, zeta = 1, which left the tip 2.04 mm
      # from the plane's allowed point under the condition). The rate bound does not limit it
      # (224 x 59.9 kg across); the joints' dry friction under the latency does: of zeta = 1,
      # 1.25, 1.5, 1.75 the condition's worst run is furthest inside D 0.5 mm and tip 2 mm at
      # 1.25 (studies/latency.py, "lateral damping"). D = 1500 a a^T + 3050 (I - a a^T), a =
      # (0, 0.7071, -0.7071), the insertion's direction
      damping: [[3050.0, 0.0, 0.0], [0.0, 2275.0, 775.0], [0.0, 775.0, 2275.0]]   # [N s/m]
      reference:
        type: min_jerk_waypoints
        points:                            # along the shaft from the trocar
          - [0.0, 0.5, 0.1]                # 0 mm
          - [0.0, 0.555657, 0.044343]      # 80 mm: 5 mm beyond the plane
          - [0.0, 0.55, 0.05]              # 70.7 mm: the target
        times: [0.0, 2.0, 3.5]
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
  duration: 5.0
  timestep: 0.00025
  control_period: 0.001
  integrator: implicitfast
