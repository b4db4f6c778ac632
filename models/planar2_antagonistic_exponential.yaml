# The two-link planar arm of planar2_rigid.yaml with antagonistic variable stiffness joints.
name: planar2_antagonistic_exponential
family: antagonistic
description: Two-link planar arm with antagonistic VSA joints, exponential transmission (seed 000).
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
  kappa1: 1.0      # the springs' stiffness scale of each joint (antagonistic.stiffness_scale), estimated
  kappa2: 1.0      # on line by control.estimate: the real springs are known to ~10 %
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
  deflection: [-0.3, 0.3]   # q - p, rad
  s: [1.0, 3.0]             # theta_a + theta_b, rad
  ds: [-2, 2]
  tau_k: [-5, 5]
  sigma: [80, 150]          # N m/rad; sigma > c |T| is needed for a real (p_d, s_d)
  dsigma: [-50, 50]
  ddsigma: [-500, 500]
  tau: [-20, 20]
antagonistic:
  motor_inertia: [0.01, 0.008]   # B, kg m^2 per motor
  transmission: exponential      # f = exp(a s), g = b sinh(c (q - p)), h = d (cosh(c (q - p)) exp(a s) - 1)
  preset_parameters: {a: 1.0, b: 5.0, c: 2.0, d: 0.1}
  stiffness_scale: [kappa1, kappa2]   # F(s) g and h times kappa_i (sigma too)
control:
  # laws beside feedback linearization (controller_<law>): the feedforward with a PD on each motor channel,
  # the PD with gravity compensation, and the LQ state feedback; their gains derived from the model (vsagen info)
  laws: [feedback_linearization, feedforward_pd, motor_pd, lqr]
  tracking: {poles: [-25, -25, [-20, 15]]}
  stiffness_tracking: {poles: [-30, -30]}
  # kappa by recursive least squares on the motors' rows of the dynamics (parameter_estimator_step): the
  # laws run at the estimate, so the stiffness the springs really give is sigma_d
  estimate: {params: [kappa1, kappa2]}
  compensate_load: true          # controller and feedforward take tau_ext_hat, the momentum observer's estimate
# `vsagen simulate` default: position and stiffness tracking; the momentum observer runs alongside and
# its estimate feeds the compensated laws (try --load 0.5,-0.3 for an external torque step: the run
# without the compensation is reported alongside).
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
      initial: [110, 100]
      sine: {amplitude: [20, 20], frequency: 0.25, start: 0.25, ramp: 0.5}
  initial_error: {q: [0.02, -0.02], sigma: [5, 5]}
  observer: {gains: 50}
  compensate_load: true
  expect: {position: 1.0e-4, stiffness: 1.0e-4}
