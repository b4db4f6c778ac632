# The two-link planar arm of planar2_rigid.yaml with elastic joints (Spong's model).
name: planar2_elastic
family: elastic
description: Two-link planar arm with elastic joints; payload mass m2 as a runtime parameter.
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
  motor_inertia: [0.05, 0.03]    # kg m^2, reflected through the gear
  motor_damping: [0.05, 0.05]    # N m s/rad
# how far the real robot may be from this model (vsagen robustness' default plants; robust_fl's rho)
uncertainty: {mass: 0.2, stiffness: 0.1, motor_inertia: 0.1}
control:
  tracking: {poles: [-25, -25, [-20, 15]]}
  # laws beside feedback linearization (controller_<law>): the feedforward with a motor-side PD, the PD
  # with gravity compensation, the LQ state feedback, torque feedback with motor PD (passivity),
  # Spong's composite control (the rigid computed torque with a fast damping of the spring), and feedback
  # linearization with a Lyapunov term robust to the uncertainty section (robust_fl);
  # their gains derived from the model (vsagen info)
  laws: [feedback_linearization, feedforward_pd, motor_pd, lqr, passivity, composite, robust_fl]
# `vsagen simulate` default: rest-to-rest moves and a faded-in sine, from an initial error, at 1 kHz.
experiment:
  duration: 4.0
  rate: 1000
  transient: 1.0
  reference:
    q:
      initial: [0.0, 0.0]
      moves:
        - {to: [0.8, -0.6], start: 0.5, duration: 1.5}
      sine: {amplitude: [0.1, 0.15], frequency: 0.5, start: 2.0, ramp: 0.5}
  initial_error: {q: [0.02, -0.02]}
  expect: {position: 2.0e-4}    # measured 4.5e-5; controller_continuous (--continuous) 2.3e-3, the ZOH's error
