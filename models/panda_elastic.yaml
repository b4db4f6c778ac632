# Imported from panda.urdf by vsagen import-urdf 0.1.0 (URDF sha256 63792d2679f22c4e).
# Fixed joints merged into the body they hang from (or the fixed base): panda_joint8, panda_hand_joint, panda_hand_tcp_joint.
# Locked at zero and merged: panda_finger_joint1, panda_finger_joint2.
name: panda_elastic
family: elastic
description: "Franka Panda (example-robot-data panda.urdf, fingers locked) with elastic joints"
gravity: [0, 0, -9.81]
links:
  - name: panda_link1
    parent: base
    joint:
      name: panda_joint1
      type: revolute
      axis: [0.0, 0.0, 1.0]
      origin: {xyz: [0.0, 0.0, 0.333], rpy: [0.0, 0.0, 0.0]}
      damping: 0.003
    mass: 4.970684
    com: [0.003875, 0.002081, -0.04762]
    inertia: {ixx: 0.70337, iyy: 0.70661, izz: 0.009117, ixy: -0.000139, ixz: 0.006772, iyz: 0.019169}
  - name: panda_link2
    parent: panda_link1
    joint:
      name: panda_joint2
      type: revolute
      axis: [0.0, 0.0, 1.0]
      origin: {xyz: [0.0, 0.0, 0.0], rpy: [-1.5707963267948966, 0.0, 0.0]}
      damping: 0.003
    mass: 0.646926
    com: [-0.003141, -0.02872, 0.003495]
    inertia: {ixx: 0.007962, iyy: 0.02811, izz: 0.025995, ixy: -0.003925, ixz: 0.010254, iyz: 0.000704}
  - name: panda_link3
    parent: panda_link2
    joint:
      name: panda_joint3
      type: revolute
      axis: [0.0, 0.0, 1.0]
      origin: {xyz: [0.0, -0.316, 0.0], rpy: [1.5707963267948966, 0.0, 0.0]}
      damping: 0.003
    mass: 3.228604
    com: [0.027518, 0.039252, -0.066502]
    inertia: {ixx: 0.037242, iyy: 0.036155, izz: 0.01083, ixy: -0.004761, ixz: -0.011396, iyz: -0.012805}
  - name: panda_link4
    parent: panda_link3
    joint:
      name: panda_joint4
      type: revolute
      axis: [0.0, 0.0, 1.0]
      origin: {xyz: [0.0825, 0.0, 0.0], rpy: [1.5707963267948966, 0.0, 0.0]}
      damping: 0.003
    mass: 3.587895
    com: [-0.05317, 0.104419, 0.027454]
    inertia: {ixx: 0.025853, iyy: 0.019552, izz: 0.028323, ixy: 0.007796, ixz: -0.001332, iyz: 0.008641}
  - name: panda_link5
    parent: panda_link4
    joint:
      name: panda_joint5
      type: revolute
      axis: [0.0, 0.0, 1.0]
      origin: {xyz: [-0.0825, 0.384, 0.0], rpy: [-1.5707963267948966, 0.0, 0.0]}
      damping: 0.003
    mass: 1.225946
    com: [-0.011953, 0.041065, -0.038437]
    inertia: {ixx: 0.035549, iyy: 0.029474, izz: 0.008627, ixy: -0.002117, ixz: -0.004037, iyz: 0.000229}
  - name: panda_link6
    parent: panda_link5
    joint:
      name: panda_joint6
      type: revolute
      axis: [0.0, 0.0, 1.0]
      origin: {xyz: [0.0, 0.0, 0.0], rpy: [1.5707963267948966, 0.0, 0.0]}
      damping: 0.003
    mass: 1.666555
    com: [0.060149, -0.014117, -0.010517]
    inertia: {ixx: 0.001964, iyy: 0.004354, izz: 0.005433, ixy: 0.000109, ixz: -0.001158, iyz: 0.000341}
  - name: panda_link7
    parent: panda_link6
    joint:
      name: panda_joint7
      type: revolute
      axis: [0.0, 0.0, 1.0]
      origin: {xyz: [0.088, 0.0, 0.0], rpy: [1.5707963267948966, 0.0, 0.0]}
      damping: 0.003
    mass: 1.4955219999999998
    com: [0.001720874297628655, 0.0013603544171612294, 0.10048528114865579]
    inertia: {ixx: 0.016529853712634622, iyy: 0.01410724864216184, izz: 0.0066769555566409565, ixy: 0.0003948922971191778, ixz: -0.0007066957106145016, iyz: -0.0010511053270467077}
ranges:
  q:
    - [-2.8973, 2.8973]  # panda_joint1: URDF limit
    - [-1.7628, 1.7628]  # panda_joint2: URDF limit
    - [-2.8973, 2.8973]  # panda_joint3: URDF limit
    - [-3.0718, -0.0698]  # panda_joint4: URDF limit
    - [-2.8973, 2.8973]  # panda_joint5: URDF limit
    - [-0.0175, 3.7525]  # panda_joint6: URDF limit
    - [-2.8973, 2.8973]  # panda_joint7: URDF limit
  dq:
    - [-2.175, 2.175]  # panda_joint1: URDF limit
    - [-2.175, 2.175]  # panda_joint2: URDF limit
    - [-2.175, 2.175]  # panda_joint3: URDF limit
    - [-2.175, 2.175]  # panda_joint4: URDF limit
    - [-2.61, 2.61]  # panda_joint5: URDF limit
    - [-2.61, 2.61]  # panda_joint6: URDF limit
    - [-2.61, 2.61]  # panda_joint7: URDF limit
  ddq:
    - [-5.0, 5.0]  # panda_joint1: default: URDF has no acceleration limit
    - [-5.0, 5.0]  # panda_joint2: default: URDF has no acceleration limit
    - [-5.0, 5.0]  # panda_joint3: default: URDF has no acceleration limit
    - [-5.0, 5.0]  # panda_joint4: default: URDF has no acceleration limit
    - [-5.0, 5.0]  # panda_joint5: default: URDF has no acceleration limit
    - [-5.0, 5.0]  # panda_joint6: default: URDF has no acceleration limit
    - [-5.0, 5.0]  # panda_joint7: default: URDF has no acceleration limit
  deflection:  # theta - q at the effort limit: tau_max / K
    - [-0.0145, 0.0145]  # panda_joint1
    - [-0.0145, 0.0145]  # panda_joint2
    - [-0.0174, 0.0174]  # panda_joint3
    - [-0.0174, 0.0174]  # panda_joint4
    - [-0.0048, 0.0048]  # panda_joint5
    - [-0.0048, 0.0048]  # panda_joint6
    - [-0.0048, 0.0048]  # panda_joint7
  tau:
    - [-87.0, 87.0]  # panda_joint1: URDF limit
    - [-87.0, 87.0]  # panda_joint2: URDF limit
    - [-87.0, 87.0]  # panda_joint3: URDF limit
    - [-87.0, 87.0]  # panda_joint4: URDF limit
    - [-12.0, 12.0]  # panda_joint5: URDF limit
    - [-12.0, 12.0]  # panda_joint6: URDF limit
    - [-12.0, 12.0]  # panda_joint7: URDF limit
# Actuator data of a harmonic-drive arm of this size (not in the URDF): joint stiffness K in N m/rad,
# motor inertia B reflected through the gear (rotor inertia x ratio^2) in kg m^2, motor damping D_m.
elastic:
  stiffness: [6000.0, 6000.0, 5000.0, 5000.0, 2500.0, 2500.0, 2500.0]
  motor_inertia: [0.4, 0.4, 0.3, 0.3, 0.1, 0.1, 0.1]
  motor_damping: 0.2
# how far the real robot may be from this model (vsagen robustness' default plants; robust_fl's rho)
uncertainty: {mass: 0.2, stiffness: 0.1, motor_inertia: 0.1}
control:
  # closed-loop poles of the tracking error: e^(4) + P3 e^(3) + ... + P0 e = 0, per joint
  tracking: {poles: [-20, -20, -20, -20]}
  # laws beside feedback linearization (controller_<law>): the feedforward with a motor-side PD, the PD
  # with gravity compensation, the LQ state feedback, torque feedback with motor PD (passivity),
  # Spong's composite control (the rigid computed torque with a fast damping of the spring), and feedback
  # linearization with a Lyapunov term robust to the uncertainty section (robust_fl);
  # their gains derived from the model (vsagen info)
  laws: [feedback_linearization, feedforward_pd, motor_pd, lqr, passivity, composite, robust_fl]
  rate: 1000                     # Hz, the firmware's loop: `controller` is the sampled-data law for it
# `vsagen simulate` default: from the ready pose, every joint moves 0.2 rad rest-to-rest, at 1 kHz,
# with the sampled-data controller: 1.2e-4 rad after the transient; controller_continuous
# (`--continuous`) 7.1e-3 rad, the zero-order hold against wrist modes up to 120 Hz (vsagen info).
experiment:
  duration: 2.0
  rate: 1000
  transient: 0.5
  reference:
    q:
      initial: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
      moves:
        - {to: [0.2, -0.585, 0.2, -2.156, 0.2, 1.771, 0.985], start: 0.1, duration: 1.5}
  expect: {position: 1.0e-3}
