# The two-link planar arm of seed 003 in closed form: M(q) and N(q, dq) written out.
# Same parameters as planar2_rigid.yaml: the two models must agree to 1e-12.
name: planar2_closed_form
family: rigid
description: Two-link planar arm (seed 003), explicit M(q) and N(q, dq).
parameters:
  l1: 0.5
  lc1: 0.25
  lc2: 0.2
  m1: 2.0
  I1: m1*l1**2/12
  I2: 0.02
  d1: 0.1
  d2: 0.1
  g0: 9.81
runtime_parameters:
  m2: 1.5
explicit:
  mass_matrix:
    - ["I1 + I2 + m1*lc1**2 + m2*(l1**2 + lc2**2 + 2*l1*lc2*cos(q2))", "I2 + m2*(lc2**2 + l1*lc2*cos(q2))"]
    - ["I2 + m2*(lc2**2 + l1*lc2*cos(q2))", "I2 + m2*lc2**2"]
  bias:
    - "-m2*l1*lc2*sin(q2)*(2*dq1*dq2 + dq2**2) + (m1*lc1 + m2*l1)*g0*cos(q1) + m2*lc2*g0*cos(q1 + q2) + d1*dq1"
    - "m2*l1*lc2*sin(q2)*dq1**2 + m2*lc2*g0*cos(q1 + q2) + d2*dq2"
ranges:
  q: [-3.14159, 3.14159]
  dq: [-3, 3]
  ddq: [-10, 10]
  tau: [-20, 20]
control:
  computed_torque: {omega_n: 20, zeta: 1}
