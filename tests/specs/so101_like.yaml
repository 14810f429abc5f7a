# Test arm (not shipped): a 5-joint desktop arm shaped like the SO-101 (shoulder pan, shoulder
# lift, elbow flex, wrist flex, wrist roll; geared hobby servos of about 3 N m), written for
# this project as a DH table: link lengths and masses of that size, thin-rod inertias, the
# servos' reflected rotor inertia, and position limits of that range. The tool point lies on
# the wrist roll axis, 10 cm past the wrist: the roll does not move it, so the position task
# (m = 3) leaves two joint directions to the null space and the approach-axis task (m = 5)
# none.
name: so101_like
convention: standard
gravity: [0, 0, -9.81]
tool: [0, 0, 0]
joints:
  - {type: revolute, a: 0, alpha: pi/2, d: 0.10, theta: 0, mass: 0.25, com: [0, -0.03, 0],
     inertia: [4.0e-4, 2.0e-4, 4.0e-4, 0, 0, 0], rotor_inertia: 0.01, viscous: 0.05,
     coulomb: 0.05, limits: {lower: -1.92, upper: 1.92, velocity: 4.0, effort: 3.0}}
  - {type: revolute, a: 0.116, alpha: 0, d: 0, theta: pi/2, mass: 0.15, com: [-0.058, 0, 0],
     inertia: [1.0e-5, 1.8e-4, 1.8e-4, 0, 0, 0], rotor_inertia: 0.01, viscous: 0.05,
     coulomb: 0.05, limits: {lower: -1.745, upper: 1.745, velocity: 4.0, effort: 3.0}}
  - {type: revolute, a: 0.135, alpha: 0, d: 0, theta: -pi/2, mass: 0.12, com: [-0.067, 0, 0],
     inertia: [8.0e-6, 1.9e-4, 1.9e-4, 0, 0, 0], rotor_inertia: 0.01, viscous: 0.05,
     coulomb: 0.05, limits: {lower: -1.69, upper: 1.69, velocity: 4.0, effort: 3.0}}
  - {type: revolute, a: 0, alpha: pi/2, d: 0, theta: pi/2, mass: 0.08, com: [0, 0, 0],
     inertia: [2.0e-5, 2.0e-5, 2.0e-5, 0, 0, 0], rotor_inertia: 0.01, viscous: 0.05,
     coulomb: 0.05, limits: {lower: -1.66, upper: 1.66, velocity: 4.0, effort: 3.0}}
  - {type: revolute, a: 0, alpha: 0, d: 0.10, theta: 0, mass: 0.10, com: [0.03, 0, -0.05],
     inertia: [9.0e-5, 9.0e-5, 5.0e-6, 0, 0, 0], rotor_inertia: 0.01, viscous: 0.05,
     coulomb: 0.05, limits: {lower: -2.74, upper: 2.84, velocity: 4.0, effort: 3.0}}
