# Test arm (not shipped): a dense 3-joint arm from a seeded generator: every a and d
# nonzero, twists off pi/2, centres of mass off every axis and full inertia tensors
# (principal moments satisfying the triangle inequality with margin, rotated).
name: dense3
convention: standard
gravity: [0, 0, -9.81]
tool: [0.02, -0.01, 0.08]
joints:
  - {type: revolute, a: 0.0950, alpha: pi/2, d: 0.1748, theta: -0.471, mass: 1.166, com: [0.0685, -0.0687, -0.0592], inertia: [0.057169, 0.073027, 0.063386, 0.001750, 0.005874, 0.005449], rotor_inertia: 0.294}
  - {type: revolute, a: 0.1216, alpha: 0.3, d: 0.1884, theta: -0.016, mass: 2.09, com: [0.0147, -0.0424, 0.0484], inertia: [0.021993, 0.067285, 0.070239, -0.011650, -0.002879, -0.000246], rotor_inertia: 0.020}
  - {type: revolute, a: 0.1203, alpha: -pi/2, d: 0.1364, theta: 0.406, mass: 3.638, com: [-0.0257, -0.0773, -0.0544], inertia: [0.054563, 0.076041, 0.085282, -0.020212, 0.006291, -0.004379], rotor_inertia: 0.253}
