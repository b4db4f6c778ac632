# The single-link flexible joint of seed 002 (Spong):
#   I q'' + M g L sin q + K (q - theta) = 0,   J theta'' - K (q - theta) = u
# Its Psi, alpha, decoupling and Psi^-1 have closed forms that the tests compare against.
name: link1_elastic
family: elastic
description: Single-link flexible joint (seed 002), I q'' + MgL sin q + K (q - theta) = 0, J theta'' + K (theta - q) = u.
parameters:
  I: 0.031       # kg m^2, link inertia about the joint
  MgL: 0.8       # N m, gravity torque amplitude M g L
  K: 31.0        # N m/rad, joint stiffness
  J: 0.004       # kg m^2, motor inertia
explicit:
  mass_matrix: [["I"]]
  bias: ["MgL*sin(q1)"]
elastic:
  stiffness: K
  motor_inertia: J
ranges:
  q: [-3.14159, 3.14159]
  dq: [-3, 3]
  deflection: [-0.2, 0.2]
  tau: [-2, 2]
control:
  tracking: {poles: [-20, -20, [-15, 10]]}
# `vsagen simulate` default: a half-turn swing up against gravity and back, at 1 kHz.
experiment:
  duration: 4.0
  rate: 1000
  transient: 1.0
  reference:
    q:
      initial: 0.0
      moves:
        - {to: 1.5, start: 0.5, duration: 1.5}
        - {to: 0.5, start: 2.5, duration: 1.0}
  initial_error: {q: 0.02}
  expect: {position: 2.0e-4}
