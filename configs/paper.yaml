# yaml-language-server: $schema=scenario.schema.json
# The simulation study of Sandoval, Vieyres and Poisson (RA-MIS, KUKA LBR iiwa 7 R800), with the
# paper's parameters exactly. Where the paper is silent (its frames, the trajectory's timing,
# the collision's geometry) the choice is marked "not in the paper".
name: paper
description: >
  Tool-tip Cartesian impedance > RCM (scalar distance) > joint compliance, null-space
  projectors, insertion of 7.07 cm along the shaft over 0-2 s, collision on link 3 at 3-4 s.

robot:
  model: iiwa7
  base:                       # not in the paper: the one placement consistent with its numbers
    position: [0.0, 0.0, -0.34]
    rpy_deg: [0.0, 0.0, 180.0]
  tool:
    length: 0.1742            # not in the paper: puts the tool tip at the trocar at q(0)
    radius: 0.004
  # Not in the paper: the drives' reflected rotor inertia [kg m^2]. Without it the A7 mode
  # (link inertia 3e-4 kg m^2 against K_j = 100 N m/rad, ~580 rad/s) is unstable at 1 kHz with
  # zero-order hold and the run diverges right after q_d latches (2.7 s); see the README.
  armature: 0.01
  # Not in the paper: viscous friction of the joints [N m s/rad], in the plant only (the
  # controller does not model it). Without it the scalar RCM lets the posture task pull the
  # shaft sideways around the trocar and the 30 s run goes unstable; see the README.
  joint_damping: 0.5
  q0_deg: [15.2, 31.9, 50.5, 115.9, -127.3, 49.0, 0.0]

scene:
  trocar: [0.0, 0.5, 0.1]     # P_trocar [m]

controller:
  solver: projector
  compensation: {gravity: true, coriolis: true}
  stack:                      # highest priority first
    - name: tool_tip
      type: cartesian_impedance
      frame: tool_tip
      stiffness: 700.0        # K_C = 700 I [N/m]
      damping: 70.0           # D_C = 70 I [N s/m]
      reference:              # timing not in the paper: minimum jerk over 0-2 s, then hold
        type: min_jerk_line
        start: [0.0, 0.5, 0.1]      # the trocar, where the tool tip starts
        goal: [0.0, 0.55, 0.05]     # Target [m]
        t_start: 0.0
        t_end: 2.0
    - name: rcm
      type: rcm
      formulation: distance   # t = D, the paper's scalar form
      stiffness: 500.0        # K_R [N/m]
      damping: 50.0           # D_R [N s/m]
    - name: posture
      type: joint_compliance
      stiffness: 100.0        # K_j = 100 I [N m/rad]
      damping_ratio: 30.0     # d_j [1/s], D_j = d_j M(q)
      reference:
        type: latch           # q_d = q until 2.7 s, then q(2.7 s)
        t_latch: 2.7

simulation:
  duration: 6.0
  # 4 physics steps per control tick, so the plant is close to continuous time; with one
  # semi-implicit step per tick the integrator itself damps the A7 instability away.
  timestep: 0.00025
  control_period: 0.001
  integrator: implicitfast

events:
  - type: collision           # link 3 against a compliant environment, k_e = 30 N m/rad
    name: link3_contact
    link: link_3
    t_start: 3.0
    t_end: 4.0
    stiffness: 30.0
