# The two-link planar arm of planar2_rigid.yaml with antagonistic variable stiffness joints.
name: planar2_antagonistic_quadratic
family: antagonistic
description: Two-link planar arm with antagonistic VSA joints, quadratic transmission (seed 000).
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
  deflection: [-0.3, 0.3]
  s: [0.5, 2.0]
  ds: [-2, 2]
  tau_k: [-5, 5]
  sigma: [25, 45]
  dsigma: [-20, 20]
  ddsigma: [-200, 200]
  tau: [-20, 20]
antagonistic:
  motor_inertia: [0.01, 0.008]
  transmission: quadratic        # f = a1 s + a2, g = q - p, h = b1 s^2 + b2 (q - p)^2
  preset_parameters: {a1: 20.0, a2: 10.0, b1: 1.0, b2: 0.5}
control:
  tracking: {poles: [-25, -25, [-20, 15]]}
  stiffness_tracking: {poles: [-30, -30]}
# `vsagen simulate` default: position and stiffness tracking; the momentum observer runs alongside
# (try --load 0.5,-0.3 for an external torque step).
experiment:
  duration: 4.0
  rate: 1000
  transient: 1.0
  reference:
    q:
      initial: [0.0, 0.0]
      moves:
        - {to: [0.8, -0.6], start: 0.5, duration: 1.5}
    sigma:
      initial: [35, 35]
      sine: {amplitude: [5, 5], frequency: 0.25, start: 0.25, ramp: 0.5}
  initial_error: {q: [0.02, -0.02], sigma: [2, 2]}
  observer: {gains: 50}
  expect: {position: 1.0e-4, stiffness: 1.0e-4}
