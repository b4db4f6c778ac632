# planar2_elastic.yaml as the complete model: the rotor of joint 2 rides on link 1, and its spin
# couples with the links (seed 000, "Feedback linearization of the complete model"). With parallel
# joint axes the coupling S_12 = n_2 I_r,2 (gear ratio x rotor spin inertia) is constant.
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
  gear2: 50        # gear ratio of joint 2
  rotor2: 1.2e-5   # kg m^2, spin inertia of rotor 2 (motor_inertia[1] = gear2^2 rotor2 = 0.03)
runtime_parameters:
  m2: 1.5          # kg, link 2 with its payload: input p of every function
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
  motor_inertia: [0.05, 0.03]    # kg m^2, reflected through the gear
  motor_damping: [0.05, 0.05]    # N m s/rad
  coupling: [[0, gear2*rotor2], [0, 0]]   # S: M ddq + S ddtheta + ... = 0, S^T ddq + B ddtheta + ... = tau
control:
  # relative degree 6 after the extension: e^(6) + P5 e^(5) + ... + P0 e = 0
  tracking: {poles: [-25, -25, -25, -25, [-20, 15]]}
# `vsagen simulate` default: faded-in sines (the relative degree is 6; a rest-to-rest polynomial
# has a jump in its 5th derivative), from an initial error. The zero-order hold of tau over a
# sample costs much more here than in the reduced model: tau_1 is a static function of the fast
# states inside the compensator's output map, so the error is first order in the sample period
# (2e-2 rad at 3 kHz, 7e-3 at 10 kHz, 2.5e-3 at 30 kHz; in continuous time it decays to 1e-11).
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
