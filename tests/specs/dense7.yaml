# Test arm (not shipped): a dense 7-joint arm from a seeded generator: every a and d
# nonzero, twists off pi/2, centres of mass off every axis and full inertia tensors
# (principal moments satisfying the triangle inequality with margin, rotated).
name: dense7
convention: standard
gravity: [0, 0, -9.81]
tool: [0.02, -0.01, 0.08]
joints:
  - {type: revolute, a: 0.0950, alpha: pi/2, d: 0.1748, theta: -0.471, mass: 1.166, com: [0.0685, -0.0687, -0.0592], inertia: [0.057169, 0.073027, 0.063386, 0.001750, 0.005874, 0.005449], rotor_inertia: 0.294}
  - {type: revolute, a: 0.1216, alpha: 0.3, d: 0.1884, theta: -0.016, mass: 2.09, com: [0.0147, -0.0424, 0.0484], inertia: [0.021993, 0.067285, 0.070239, -0.011650, -0.002879, -0.000246], rotor_inertia: 0.020}
  - {type: revolute, a: 0.1203, alpha: -pi/2, d: 0.1364, theta: 0.406, mass: 3.638, com: [-0.0257, -0.0773, -0.0544], inertia: [0.054563, 0.076041, 0.085282, -0.020212, 0.006291, -0.004379], rotor_inertia: 0.253}
  - {type: revolute, a: 0.2132, alpha: -1.1, d: -0.0818, theta: 0.239, mass: 1.38, com: [-0.0701, 0.0157, 0.0633], inertia: [0.057598, 0.034447, 0.048293, -0.015839, -0.008732, -0.021328], rotor_inertia: 0.294}
  - {type: revolute, a: 0.3794, alpha: 0.7, d: 0.1352, theta: -0.186, mass: 3.859, com: [-0.0736, -0.0692, -0.0154], inertia: [0.044201, 0.058558, 0.073444, 0.023109, -0.003974, -0.003598], rotor_inertia: 0.238}
  - {type: revolute, a: 0.3631, alpha: pi/2, d: -0.2398, theta: -0.465, mass: 2.117, com: [-0.0539, 0.0798, -0.0570], inertia: [0.024507, 0.030340, 0.022855, -0.000308, -0.006119, -0.006502], rotor_inertia: 0.171}
  - {type: revolute, a: 0.2729, alpha: -0.45, d: -0.1312, theta: -0.148, mass: 1.088, com: [-0.0296, -0.0168, 0.0660], inertia: [0.017332, 0.018058, 0.018191, -0.000215, 0.001500, 0.000677], rotor_inertia: 0.243}
