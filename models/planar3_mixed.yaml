# A three-link planar arm with one transmission of each kind (DESIGN 8.7): joint 1 variable
# stiffness (k = tau_k), joint 2 elastic, joint 3 rigid. Static feedback cannot linearize it (the
# rigid torque reaches every q'' through M^-1); the compensator delays the rigid torque and the
# stiffness input by two integrators, and every q then has relative degree 4, k degree 2.
name: planar3_mixed
family: mixed
description: Three-link planar arm, joint 1 variable stiffness, joint 2 elastic, joint 3 rigid.
parameters:
  l1: 0.5          # m, link lengths
  l2: 0.4
  m1: 2.0          # kg
  m2: 1.5
  m3: 0.5
gravity: [0, -9.81, 0]
links:
  - name: link1
    parent: base
    joint: {name: j1, type: revolute, axis: [0, 0, 1], damping: 0.1}
    mass: m1
    com: [0.25, 0, 0]
    inertia: {ixx: 1.0e-4, iyy: m1*l1**2/12, izz: m1*l1**2/12}
  - name: link2
    parent: link1
    joint: {name: j2, type: revolute, axis: [0, 0, 1], origin: {xyz: [l1, 0, 0]}, damping: 0.1}
    mass: m2
    com: [0.2, 0, 0]
    inertia: {ixx: 1.0e-4, iyy: m2*l2**2/12, izz: m2*l2**2/12}
  - name: link3
    parent: link2
    joint: {name: j3, type: revolute, axis: [0, 0, 1], origin: {xyz: [l2, 0, 0]}, damping: 0.05}
    mass: m3
    com: [0.1, 0, 0]
    inertia: {ixx: 1.0e-5, iyy: 0.002, izz: 0.002}
mixed:
  transmissions: [vsa, elastic, rigid]
elastic:                         # the elastic joints (joint 2)
  stiffness: 500.0               # N m/rad
  motor_inertia: 0.03            # kg m^2, reflected through the gear
  motor_damping: 0.05            # N m s/rad
vsa:                             # the vsa joints (joint 1)
  stiffness_model: direct        # k = tau_k
  motor_inertia: 0.05
  motor_damping: 0.05
ranges:
  q: [-3.14159, 3.14159]
  dq: [-3, 3]
  ddq: [-10, 10]
  deflection: [-0.1, 0.1]
  k: [20, 300]                   # N m/rad
  dk: [-100, 100]
  ddk: [-1000, 1000]
  tau: [-20, 20]
control:
  tracking: {poles: [-25, -25, [-20, 15]]}
  stiffness_tracking: {poles: [-30, -30]}
# `vsagen simulate` default: every joint moves rest-to-rest (degree-9 polynomials) while the vsa
# joint's stiffness follows a faded-in sine, from an initial error, at 1 kHz: 6.5e-5 rad with the
# sampled-data controller. With controller_continuous (--continuous) the zero-order hold of the
# torques costs an error first order in the sample period: 6.1e-3 rad (the light rigid link 3) at
# 1 kHz, 6.2e-4 at 10 kHz, 6.2e-5 at 100 kHz.
experiment:
  duration: 4.0
  rate: 1000
  transient: 1.0
  reference:
    q:
      initial: [0.0, 0.3, -0.3]
      moves:
        - {to: [0.6, -0.2, 0.4], start: 0.5, duration: 1.5}
    k:
      initial: 120
      sine: {amplitude: 40, frequency: 0.25, start: 0.25, ramp: 0.5}
  initial_error: {q: [0.02, -0.02, 0.02], k: 10}
  expect: {position: 3.0e-4, stiffness: 1.0e-3}
