# Imported by vsagen import-urdf 0.1.0: where from, the fixed joints merged, the joints locked
# and the names changed into C identifiers are under 'imported'.
name: ur5_elastic
family: elastic
description: "Universal Robots UR5 (example-robot-data ur5_robot.urdf) with elastic joints, soft wrist"
gravity: [0.0, 0.0, -9.81]
links:
- name: shoulder_link
  parent: base
  joint:
    name: shoulder_pan_joint
    type: revolute
    axis: [0.0, 0.0, 1.0]
    origin:
      xyz: [0.0, 0.0, 0.089159]
      rpy: [0.0, 0.0, 0.0]
    damping: 0.0
  mass: 3.7
  com: [0.0, 0.0, 0.0]
  inertia: {ixx: 0.010267495893, iyy: 0.010267495893, izz: 0.00666, ixy: 0.0, ixz: 0.0, iyz: 0.0}
- name: upper_arm_link
  parent: shoulder_link
  joint:
    name: shoulder_lift_joint
    type: revolute
    axis: [0.0, 1.0, 0.0]
    origin:
      xyz: [0.0, 0.13585, 0.0]
      rpy: [0.0, 1.57079632679, 0.0]
    damping: 0.0
  mass: 8.393
  com: [0.0, 0.0, 0.28]
  inertia: {ixx: 0.22689067591, iyy: 0.22689067591, izz: 0.0151074, ixy: 0.0, ixz: 0.0, iyz: 0.0}
- name: forearm_link
  parent: upper_arm_link
  joint:
    name: elbow_joint
    type: revolute
    axis: [0.0, 1.0, 0.0]
    origin:
      xyz: [0.0, -0.1197, 0.425]
      rpy: [0.0, 0.0, 0.0]
    damping: 0.0
  mass: 2.275
  com: [0.0, 0.0, 0.25]
  inertia: {ixx: 0.049443313556, iyy: 0.049443313556, izz: 0.004095, ixy: 0.0, ixz: 0.0, iyz: 0.0}
- name: wrist_1_link
  parent: forearm_link
  joint:
    name: wrist_1_joint
    type: revolute
    axis: [0.0, 1.0, 0.0]
    origin:
      xyz: [0.0, 0.0, 0.39225]
      rpy: [0.0, 1.57079632679, 0.0]
    damping: 0.0
  mass: 1.219
  com: [0.0, 0.0, 0.0]
  inertia: {ixx: 0.111172755531, iyy: 0.111172755531, izz: 0.21942, ixy: 0.0, ixz: 0.0, iyz: 0.0}
- name: wrist_2_link
  parent: wrist_1_link
  joint:
    name: wrist_2_joint
    type: revolute
    axis: [0.0, 0.0, 1.0]
    origin:
      xyz: [0.0, 0.093, 0.0]
      rpy: [0.0, 0.0, 0.0]
    damping: 0.0
  mass: 1.219
  com: [0.0, 0.0, 0.0]
  inertia: {ixx: 0.111172755531, iyy: 0.111172755531, izz: 0.21942, ixy: 0.0, ixz: 0.0, iyz: 0.0}
- name: wrist_3_link
  parent: wrist_2_link
  joint:
    name: wrist_3_joint
    type: revolute
    axis: [0.0, 1.0, 0.0]
    origin:
      xyz: [0.0, 0.0, 0.09465]
      rpy: [0.0, 0.0, 0.0]
    damping: 0.0
  mass: 0.1879
  com: [0.0, 0.0, 0.0]
  inertia: {ixx: 0.0171364731454, iyy: 0.0171364731454, izz: 0.033822, ixy: 0.0, ixz: 0.0, iyz: 0.0}
ranges:
  q:
  - [-6.28318530718, 6.28318530718]
  - [-6.28318530718, 6.28318530718]
  - [-3.14159265359, 3.14159265359]
  - [-6.28318530718, 6.28318530718]
  - [-6.28318530718, 6.28318530718]
  - [-6.28318530718, 6.28318530718]
  dq:
  - [-3.15, 3.15]
  - [-3.15, 3.15]
  - [-3.15, 3.15]
  - [-3.2, 3.2]
  - [-3.2, 3.2]
  - [-3.2, 3.2]
  ddq:
  - [-5.0, 5.0]
  - [-5.0, 5.0]
  - [-5.0, 5.0]
  - [-5.0, 5.0]
  - [-5.0, 5.0]
  - [-5.0, 5.0]
  tau:
  - [-150.0, 150.0]
  - [-150.0, 150.0]
  - [-150.0, 150.0]
  - [-28.0, 28.0]
  - [-28.0, 28.0]
  - [-28.0, 28.0]
# Actuator data of a harmonic-drive arm of this size (not in the URDF): joint stiffness K in N m/rad
# (the wrist at 700, a torque-sensing series-elastic wrist), rotors of spin inertia I_s behind a
# 100:1 gear, so B = 100^2 I_s = 0.2, 0.2, 0.15, 0.03, 0.03, 0.03 kg m^2 on the link side; D_m in N m s/rad.
elastic:
  stiffness: [6000.0, 6000.0, 4000.0, 700.0, 700.0, 700.0]
  motor_damping: 0.1
  rotors: {mass: 0.0, spin_inertia: [2.0e-5, 2.0e-5, 1.5e-5, 3.0e-6, 3.0e-6, 3.0e-6], transverse_inertia: 0.0,
           gear_ratio: 100}
  coupling: reduced
control:
  # closed-loop poles of the tracking error: e^(4) + P3 e^(3) + ... + P0 e = 0, per joint
  tracking: {poles: [-20, -20, -20, -20]}
  # laws beside feedback linearization (controller_<law>): the feedforward with a motor-side PD, the PD
  # with gravity compensation, the LQ state feedback, torque feedback with motor PD (passivity) and
  # Spong's composite control (the rigid computed torque with a fast damping of the spring);
  # their gains derived from the model (vsagen info)
  laws: [feedback_linearization, feedforward_pd, motor_pd, lqr, passivity, composite]
  rate: 1000                     # Hz, the firmware's loop: `controller` is the sampled-data law for it
# `vsagen simulate` default: from a working pose, every joint moves 0.2 rad rest-to-rest, at 1 kHz.
experiment:
  duration: 2.0
  rate: 1000
  transient: 0.5
  reference:
    q:
      initial: [0.0, -1.2, 1.2, -1.6, -1.57, 0.0]
      moves:
        - {to: [0.2, -1.0, 1.4, -1.4, -1.37, 0.2], start: 0.1, duration: 1.5}
  expect: {position: 1.0e-3}
imported:
  from: ur5_robot.urdf
  sha256: cede880fc2a987ef9dd23bbcda3e0ad1e7b1df8b58d638d100cfbff8ebc806cb
  vsagen: 0.1.0
  robot: ur5
  merged_fixed_joints: [ee_fixed_joint, base_link-base_fixed_joint, wrist_3_link-tool0_fixed_joint, world_joint]
  locked_joints: []
  renamed: []
  range_sources:
    q: [URDF limit, URDF limit, URDF limit, URDF limit, URDF limit, URDF limit]
    dq: [URDF limit, URDF limit, URDF limit, URDF limit, URDF limit, URDF limit]
    ddq: ['default: URDF has no acceleration limit', 'default: URDF has no acceleration limit', 'default:
        URDF has no acceleration limit', 'default: URDF has no acceleration limit', 'default: URDF has
        no acceleration limit', 'default: URDF has no acceleration limit']
    tau: [URDF limit, URDF limit, URDF limit, URDF limit, URDF limit, URDF limit]
