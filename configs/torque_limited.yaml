# yaml-language-server: $schema=scenario.schema.json
# Torque limits that bind: a derated arm and a heavier collision, with the surgical priority
# order (the RCM, i.e. the patient, above the tool tip). Compare the solvers with
#   hqp compare configs/torque_limited.yaml
# Why it is realistic: a collaborative arm near people is run with joint-torque limits set far
# below the drives' capacity in its safety configuration, so that no joint can push hard; here
# about 11-17 % of the data sheet (A2 20 N m against 176), with the gravity torque at q0 still
# inside them (A2 11.4, A4 16.7 N m). The collision is a person leaning on the elbow: k_e =
# 100 N m/rad pressed 3 cm in, three times the paper's.
#
# Retuned for a real arm's fieldbus as paper_improved.yaml (see there for the rule; numbers from
# studies/latency.py): 3 ms command latency, 1 % packet loss in bursts of up to 3, Coulomb
# friction 1 N m per joint, an unknown 0.2 kg on the flange. No payload here: a 1 kg instrument
# (paper_improved's) puts 21.3 N m of gravity on A4 at q0, over its derated 20 N m, and the arm
# cannot hold it (gravity alone reaches the limit at 0.72 kg). Without it the RCM is light
# (Lambda from 0.21 kg with the tip at the trocar), which leaves it the bandwidth below: under the
# condition D max is about 1.7 mm and the tip error about 3.4 mm, the target (0.5 mm, 2 mm) is
# not met (paper_improved's stiffer RCM is unstable on 0.21 kg at 3 ms).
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
    observer_gain: 500.0      # [1/s] (was 200): twice the loops' fastest crossover, 2 x 224 ->
                              # 500 (paper_improved.yaml; studies/latency.py)
    estimator: observer
    observer_torque: reported # the torque the drives report having applied (FRI)
  stack:
    - name: rcm
      type: rcm
      formulation: vector
      # Lambda 0.21-0.95 kg (no payload / 0.2 kg). D_R <= 224 x 0.214 = 48; K_R <= 48^2 /
      # (4 x 0.946) = 609 (zeta = 1 in the heaviest direction)
      stiffness: 600.0        # K_R [N/m] (was 500)
      damping: 48.0           # D_R [N s/m] (was 50: 233 rad/s on 0.214 kg)
    - name: tool_tip
      type: cartesian_impedance
      frame: tool_tip
      stiffness: 5000.0       # [N/m], the iiwa's Cartesian impedance limit
      # along the shaft Lambda 5.7-7.5 kg: D <= 224 x 5.71 = 1281 -> 1280 (was 1500); across it
      # critically damped where the insertion's lateral error peaks (1.09 s, 343 kg):
      # 2 sqrt(5000 x 343) = 2618 -> 2650. D = 1280 a a^T + 2650 (I - a a^T), a = (0, 0.7071,
      # -0.7071), the insertion's direction
      damping: [[2650.0, 0.0, 0.0], [0.0, 1965.0, 685.0], [0.0, 685.0, 1965.0]]   # [N s/m]
      reference:
        type: min_jerk_line
        start: [0.0, 0.5, 0.1]
        goal: [0.0, 0.55, 0.05]
        t_start: 0.0
        t_end: 2.0
    - name: posture
      type: joint_compliance
      # as paper_improved: the roll (A7, Lambda 0.0103 kg m^2) critically damped by d_j = 30:
      # K_A7 <= 30^2 x 0.0103 / 4 = 2.3 (100 leaves it no phase margin at 3.5 ms)
      stiffness: [100.0, 100.0, 100.0, 100.0, 100.0, 100.0, 2.3]   # [N m/rad] (A7 was 100)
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
