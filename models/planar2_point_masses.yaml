# Seed 003's two-link planar arm with point masses at the link ends, declared as a kinematic tree:
# no inertia tensors (a link without 'inertia' is a point mass at its com), the tool mounted by a
# fixed joint, and the frames forward_kinematics and jacobian give listed under 'frames'.
# Closed form (seed 003, g along -y): M11 = m1 a1^2 + m2 (a1^2 + 2 a1 a2 cos q2 + a2^2),
# M12 = m2 (a1 a2 cos q2 + a2^2), M22 = m2 a2^2, g1 = (m1 + m2) a1 g cos q1 + m2 a2 g cos(q1 + q2).
name: planar2_point_masses
family: rigid
description: Two-link planar arm (seed 003) with point masses at the link ends and a tool frame on a fixed joint.
parameters:
  a1: 0.5          # m, joint 1 to joint 2 (and to the point mass m1)
  a2: 0.4          # m, joint 2 to the point mass m2 (the tool flange)
  m1: 2.0          # kg
  m2: 1.5          # kg
gravity: [0, -9.81, 0]
links:
  - name: link1
    parent: base
    joint: {name: j1, type: revolute, axis: [0, 0, 1]}
    mass: m1
    com: [a1, 0, 0]
  - name: link2
    parent: link1
    joint: {name: j2, type: revolute, axis: [0, 0, 1], origin: {xyz: [a1, 0, 0]}}
    mass: m2
    com: [a2, 0, 0]
  - name: flange
    parent: link2
    joint: {name: flange_mount, type: fixed, origin: {xyz: [a2, 0, 0]}}
frames:
  - flange
  - {name: tcp, link: flange, origin: {xyz: [0.1, 0, 0], rpy: [0, 0, 0.5]}}   # a tool point
ranges:
  q: [-3.14159, 3.14159]
  dq: [-3, 3]
  ddq: [-10, 10]
  tau: [-40, 40]
control:
  computed_torque: {omega_n: 20, zeta: 1}
