# panda: Franka Emika Panda, 7 joints. Kinematics: the manufacturer's published
# modified-DH table (Craig convention), tool point on the flange, 0.107 m past joint 7.
#
# The inertial data are physically consistent ESTIMATES, not identified values: masses near
# the published link masses, centres of mass off every axis and full inertia tensors (each
# satisfies the triangle inequalities). Rotor inertias are estimates too, and friction is
# left out. Replace them with identified parameters before trusting absolute torques.
name: panda
convention: modified
gravity: [0, 0, -9.81]
tool: [0, 0, 0.107]
joints:
  - {type: revolute, a: 0.0, alpha: 0, d: 0.333, theta: 0, mass: 4.97, com: [0.0035, 0.0029, -0.0324], inertia: [0.7034, 0.7066, 0.0091, -0.0001, 0.0068, 0.0192], rotor_inertia: 0.2}
  - {type: revolute, a: 0.0, alpha: -pi/2, d: 0.0, theta: 0, mass: 0.65, com: [-0.0032, -0.0783, 0.0032], inertia: [0.0079, 0.0281, 0.0259, -0.0039, 0.0043, 0.0007], rotor_inertia: 0.2}
  - {type: revolute, a: 0.0, alpha: pi/2, d: 0.316, theta: 0, mass: 3.23, com: [0.0275, 0.0392, -0.0666], inertia: [0.0373, 0.0361, 0.0108, -0.0048, -0.0114, -0.0128], rotor_inertia: 0.2}
  - {type: revolute, a: 0.0825, alpha: pi/2, d: 0.0, theta: 0, mass: 3.59, com: [-0.0532, 0.1045, 0.0274], inertia: [0.0259, 0.0196, 0.0283, 0.0078, -0.0013, 0.0081], rotor_inertia: 0.2}
  - {type: revolute, a: -0.0825, alpha: -pi/2, d: 0.384, theta: 0, mass: 1.23, com: [-0.0117, 0.0425, -0.1033], inertia: [0.0356, 0.0294, 0.0086, -0.0021, 0.0002, 0.0004], rotor_inertia: 0.1}
  - {type: revolute, a: 0.0, alpha: pi/2, d: 0.0, theta: 0, mass: 1.67, com: [0.0601, -0.0141, 0.0104], inertia: [0.0020, 0.0043, 0.0054, 0.0001, -0.0012, -0.0003], rotor_inertia: 0.1}
  - {type: revolute, a: 0.088, alpha: pi/2, d: 0.0, theta: 0, mass: 0.74, com: [0.0105, -0.0043, 0.0617], inertia: [0.0125, 0.0100, 0.0048, -0.0004, -0.0012, -0.0007], rotor_inertia: 0.1}
