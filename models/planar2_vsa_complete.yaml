# planar2_vsa.yaml as the complete model (seed 000, "Feedback linearization of the complete model";
# DESIGN 8.3): each joint's motor rotor rides on the link before it and its spin couples with the
# links. The dynamic extension delays tau_k four times (theta_1 needs k_2'' through S_12 theta_2'', so
# tau_1 needs k_2^(4)) and tau twice: relative degrees 6 for q and 4 for k, 12 compensator states.
name: planar2_vsa_complete
family: vsa
description: Two-link planar arm with variable joint stiffness (k = tau_k), complete model (rotor-link coupling); dynamic feedback linearization.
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
  stiffness_model: direct        # k = tau_k
  motor_damping: [0.05, 0.05]    # N m s/rad
  rotors:                        # B = gear_ratio^2 spin_inertia = planar2_vsa's motor_inertia
    mass: 0.4                    # kg
    spin_inertia: [5.0e-4, 3.0e-4]   # kg m^2 about the joint axis
    transverse_inertia: 5.0e-5   # kg m^2
    gear_ratio: 10
  coupling: complete             # M ddq + S(q) ddtheta + ... = 0, S^T ddq + B ddtheta + ... = tau
control:
  # relative degrees after the extension: 6 for q, 4 for k
  tracking: {poles: [-25, -25, -25, -25, [-20, 15]]}
  stiffness_tracking: {poles: [-30, -30, -30, -30]}
# `vsagen simulate` default: faded-in sines for q and k (q needs 6 smooth derivatives, k 4), from an
# initial error, at 10 kHz (the ZOH error is first order in the sample period, as in
# planar2_elastic_complete).
experiment:
  duration: 3.0
  rate: 10000
  transient: 1.0
  reference:
    q:
      initial: [0.3, 0.5]
      sine: {amplitude: [0.3, 0.4], frequency: 0.5, start: 0.2, ramp: 1.0}
    k:
      initial: [120, 80]
      sine: {amplitude: [40, 30], frequency: 0.25, start: 0.25, ramp: 1.0}
  initial_error: {q: [0.01, -0.01], k: [5, 5]}
  expect: {position: 1.0e-3, stiffness: 1.0e-3}
