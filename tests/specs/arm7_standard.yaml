# Test arm (not shipped): seven joints, standard DH, one of them prismatic.
name: arm7_standard
convention: standard
gravity: [0, 0, -9.81]
tool: [0.0, 0.0, 0.1]
tool_rpy: [pi/2, 0, pi]           # the tool frame turned (tested against Pinocchio)
joints:
  - {type: revolute, a: 0.0, alpha: -pi/2, d: 0.34, theta: 0, mass: 4.0, com: [0, -0.03, 0.1], inertia: [0.1, 0.1, 0.05, 0, 0, 0], rotor_inertia: 0.3}
  - {type: revolute, a: 0.0, alpha: pi/2, d: 0.0, theta: 0, mass: 4.0, com: [0, 0.1, 0.03], inertia: [0.1, 0.05, 0.1, 0, 0, 0], rotor_inertia: 0.3}
  - {type: revolute, a: 0.05, alpha: pi/2, d: 0.4, theta: 0.1, mass: 3.0, com: [0.02, 0, -0.1], inertia: [0.06, 0.06, 0.02, 0.001, 0, 0], rotor_inertia: 0.2}
  - {type: prismatic, a: 0.0, alpha: -pi/2, d: 0.1, theta: pi/2, mass: 2.5, com: [0, -0.05, 0.02], inertia: [0.03, 0.01, 0.03, 0, 0, 0], rotor_inertia: 0.4}
  - {type: revolute, a: 0.0, alpha: -pi/2, d: 0.39, theta: 0, mass: 2.0, com: [0, 0.02, -0.1], inertia: [0.02, 0.02, 0.01, 0, 0, 0], rotor_inertia: 0.1}
  - {type: revolute, a: 0.0, alpha: pi/2, d: 0.0, theta: 0, mass: 1.0, com: [0, 0.02, 0.0], inertia: [0.005, 0.004, 0.005, 0, 0, 0], rotor_inertia: 0.05}
  - {type: revolute, a: 0.0, alpha: 0, d: 0.08, theta: 0, mass: 0.5, com: [0, 0, 0.02], inertia: [0.001, 0.001, 0.001, 0, 0, 0], rotor_inertia: 0.02}
