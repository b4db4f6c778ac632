# planar2_vsa.yaml with a damper in parallel with each variable-stiffness spring (visco-elastic VSA joints, seed 000).
name: planar2_vsa_damped
family: vsa
description: "Two-link planar arm with visco-elastic variable stiffness joints (k = tau_k, extension tau_k'' = u_k): q of relative degree 3, stable zero dynamics."
parameters:
  l1: 0.5          # m, length of link 1
  lc1: 0.25        # m, joint 1 to centre of mass of link 1
  lc2: 0.2         # m, joint 2 to centre of mass of link 2
  m1: 2.0          # kg
  I1: m1*l1**2/12  # kg m^2 about the centre of mass (z)
  I2: 0.02         # kg m^2 about the centre of mass (z)
  d1: 0.1          # N m s/rad, viscous friction
  d2: 0.1
runtime_parameters:
  m2: 1.5          # kg, link 2 with its payload: input params of every function
gravity: [0, -9.81, 0]
links:
  - name: link1
    parent: base
    joint: {name: j1, type: revolute, axis: [0, 0, 1], damping: d1}
    mass: m1
    com: [lc1, 0, 0]
    inertia: {ixx: 1.0e-4, iyy: I1, izz: I1}
  - name: link2
    parent: link1
    joint: {name: j2, type: revolute, axis: [0, 0, 1], origin: {xyz: [l1, 0, 0]}, damping: d2}
    mass: m2
    com: [lc2, 0, 0]
    inertia: {ixx: 1.0e-4, iyy: I2, izz: I2}
ranges:
  q: [-3.14159, 3.14159]
  dq: [-3, 3]
  ddq: [-10, 10]
  deflection: [-0.1, 0.1]
  k: [20, 300]        # N m/rad
  dk: [-100, 100]
  ddk: [-1000, 1000]
  tau: [-20, 20]
vsa:
  stiffness_model: direct        # k = tau_k: dynamic extension tau_k'' = u_k
  motor_inertia: [0.05, 0.03]    # kg m^2, reflected through the gear
  motor_damping: [0.05, 0.05]    # N m s/rad
  spring_damping: [4.0, 2.5]     # N m s/rad, D_s in parallel with each spring: zero dynamics at -k/D_s
control:
  tracking: {poles: [-25, [-20, 15]]}
  stiffness_tracking: {poles: [-30, -30]}
# `vsagen simulate` default (seed 000, "Simulation of a two-link planar manipulator"): simultaneous
# tracking of link positions (rest-to-rest, degree-9) and joint stiffness (a faded-in sine), from an
# initial error, with the generated C controller at 1 kHz.
experiment:
  duration: 5.0
  rate: 1000
  transient: 1.0
  reference:
    q:
      initial: [0.0, 0.0]
      moves:
        - {to: [0.8, -0.6], start: 0.5, duration: 1.5}
        - {to: [0.0, 0.0], start: 3.0, duration: 1.5}
    k:
      initial: [120, 80]
      sine: {amplitude: [40, 30], frequency: 0.25, start: 0.25, ramp: 0.5}
  initial_error: {q: [0.02, -0.02], k: [10, 5]}
  expect: {position: 5.0e-5, stiffness: 1.0e-3}   # measured 5.2e-6, 3.2e-4
