# Two-link planar arm in the vertical plane, declared as a kinematic tree.
# Same parameters as planar2_closed_form.yaml: the two models must agree to 1e-12.
name: planar2_rigid
family: rigid
description: Two-link planar arm (seed 003), kinematic tree; payload mass m2 estimated at run time.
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
  tau: [-20, 20]
control:
  computed_torque: {omega_n: 20, zeta: 1}
  laws: [computed_torque, feedforward_pd, motor_pd, lqr]   # PD+, PD with gravity compensation, LQ
  # Slotine-Li (vsagen simulate --adaptive): s = de + lambda e, tau = Y p_hat - kd s, dp_hat/dt = -gamma Y^T s
  adaptive: {lambda: 20, kd: 20, gamma: 10}
