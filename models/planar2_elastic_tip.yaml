# planar2_elastic.yaml with the tip of link 2 as the output: y = (x, y) of the point l2 along link 2.
name: planar2_elastic_tip
family: elastic
description: Two-link planar arm with elastic joints; the output is the tip position (x, y) in the plane.
parameters:
  l1: 0.5          # m, length of link 1
  l2: 0.4          # m, joint 2 to the tip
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
# The tip Jacobian has det = l1 l2 sin(q2): the arm is singular when stretched or folded, so the
# checks sample the elbow-up workspace 0.3 <= q2 <= 2.8.
outputs:
  - {name: tip, frame: link2, point: [l2, 0, 0], axes: [x, y]}
ranges:
  q: [[-3.14159, 3.14159], [0.3, 2.8]]
  dq: [-3, 3]
  ddq: [-10, 10]
  deflection: [-0.05, 0.05]
  tau: [-20, 20]
elastic:
  stiffness: [800.0, 500.0]      # N m/rad
  motor_inertia: [0.05, 0.03]    # kg m^2, reflected through the gear
  motor_damping: [0.05, 0.05]    # N m s/rad
control:
  tracking: {poles: [-25, -25, [-20, 15]]}
# `vsagen simulate` default: the tip moves 0.2 m rest to rest, then draws a circle of 5 cm radius
# (a sine and a cosine, faded in), from an initial error of 1 cm, at 1 kHz. Errors are in m.
experiment:
  duration: 5.0
  rate: 1000
  transient: 1.0
  reference:
    tip:
      initial: [0.5, 0.5]
      moves:
        - {to: [0.3, 0.6], start: 0.5, duration: 1.5}
      sine: {amplitude: [0.05, 0.05], frequency: 0.5, phase: [1.5707963267948966, 0.0], start: 2.0, ramp: 0.5}
  guess: [0.3, 1.2]              # rad, elbow up: where the inverse kinematics at t = 0 starts
  initial_error: {tip: [0.01, -0.01]}
  expect: {position: 1.0e-4}
