# The two-link planar arm of planar2_rigid.yaml with variable stiffness joints and second-order stiffness actuators.
name: planar2_vsa_second_order
family: vsa
description: Two-link planar arm with variable joint stiffness; each stiffness actuator is a second-order servo k'' = beta + gamma tau_k.
parameters:
  l1: 0.5          # m, length of link 1
  lc1: 0.25        # m, joint 1 to centre of mass of link 1
  lc2: 0.2         # m, joint 2 to centre of mass of link 2
  m1: 2.0          # kg
  I1: m1*l1**2/12  # kg m^2 about the centre of mass (z)
  I2: 0.02         # kg m^2 about the centre of mass (z)
  d1: 0.1          # N m s/rad, viscous friction
  d2: 0.1
  wk: 40.0         # rad/s, stiffness servo bandwidth
  zk: 0.7          # stiffness servo damping ratio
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
  stiffness_model: second_order  # k'' = beta(q, theta, k, dk) + gamma(q, theta, k, dk) tau_k
  motor_inertia: [0.05, 0.03]
  motor_damping: [0.05, 0.05]
  # a stiffness servo of bandwidth wk and damping zk whose gain drops by 20 % at large deflection
  beta: ["-2*zk*wk*dk1 - wk**2*k1", "-2*zk*wk*dk2 - wk**2*k2"]
  gamma: ["wk**2*(1 - 0.2*sin(q1 - theta1)**2)", "wk**2*(1 - 0.2*sin(q2 - theta2)**2)"]
control:
  tracking: {poles: [-25, -25, [-20, 15]]}
  stiffness_tracking: {poles: [-30, -30]}
# `vsagen simulate` default: simultaneous position and stiffness tracking, as planar2_vsa.yaml.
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
  expect: {position: 5.0e-5, stiffness: 2.0e-5}
