# planar2_elastic_complete.yaml as the reduced model (Spong): the rotors' mass and transverse
# inertia are part of the links, their spin only B = n^2 I_spin; no spin-link coupling. Its
# controller on the complete plant: vsagen simulate models/planar2_elastic_complete.yaml
# --compare models/planar2_elastic_reduced.yaml.
name: planar2_elastic_reduced
family: elastic
description: Two-link planar elastic arm with the rotors of planar2_elastic_complete, reduced model (no spin-link coupling).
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
  deflection: [-0.05, 0.05]
  tau: [-20, 20]
elastic:
  stiffness: [800.0, 500.0]      # N m/rad
  motor_damping: [0.05, 0.05]    # N m s/rad
  rotors:                        # motor inertia B = gear_ratio^2 spin_inertia = 0.01 kg m^2
    mass: 0.4                    # kg
    spin_inertia: 1.0e-4         # kg m^2 about the joint axis
    transverse_inertia: 5.0e-5   # kg m^2 about the axes across it
    gear_ratio: 10
  coupling: reduced
control:
  tracking: {poles: [-25, -25, [-20, 15]]}
# `vsagen simulate` default: the sines of planar2_elastic_complete, at 1 kHz (on its own plant).
experiment:
  duration: 3.0
  rate: 1000
  transient: 1.0
  reference:
    q:
      initial: [0.3, 0.5]
      sine: {amplitude: [0.3, 0.4], frequency: 0.5, start: 0.2, ramp: 1.0}
  initial_error: {q: [0.01, -0.01]}
  expect: {position: 2.0e-4}
