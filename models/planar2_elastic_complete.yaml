# planar2_elastic.yaml as the complete model (seed 000, "Feedback linearization of the complete
# model"; DESIGN 8.3): each joint's motor rotor rides on the link before it, centred at the joint,
# and its spin couples with the links: S_12 = n_2 I_spin,2 here (parallel axes).
name: planar2_elastic_complete
family: elastic
description: Two-link planar elastic arm, complete model (rotor-link coupling); dynamic feedback linearization.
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
  coupling: complete             # M ddq + S(q) ddtheta + ... = 0, S^T ddq + B ddtheta + ... = tau
control:
  # relative degree 6 after the extension: e^(6) + P5 e^(5) + ... + P0 e = 0
  tracking: {poles: [-25, -25, -25, -25, [-20, 15]]}
# `vsagen simulate` default: faded-in sines (the relative degree is 6; a rest-to-rest polynomial
# has a jump in its 5th derivative), from an initial error. The zero-order hold of tau costs much
# more here than in the reduced model: tau_1 is a static function of fast states inside the
# compensator's output map, so the error is first order in the sample period (5e-2 rad at 2 kHz,
# 1.8e-2 at 5 kHz, 8e-3 at 10 kHz, 4e-3 at 20 kHz; in continuous time it decays below 1e-8).
experiment:
  duration: 3.0
  rate: 10000
  transient: 1.0
  reference:
    q:
      initial: [0.3, 0.5]
      sine: {amplitude: [0.3, 0.4], frequency: 0.5, start: 0.2, ramp: 1.0}
  initial_error: {q: [0.01, -0.01]}
  expect: {position: 1.5e-2}
