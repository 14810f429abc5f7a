# smart3: the first three joints of a Comau SMART-3 S class arm, the robot of the paper's
# simulations (section 6).
#
# The paper used an identified dynamic model of the arm, which is not public.
# Geometry follows the public Comau Smart DH table (shoulder offset a1 = 0.15 m,
# upper arm a2 = 0.65 m, elbow offset a3 = 0.10 m, wrist point d4 = 0.65 m, taken
# here as the tool point in frame 3). The inertial and friction data below are
# STATED ESTIMATES chosen by this project for an arm of this size, not measured
# values.
name: smart3
convention: standard
gravity: [0, 0, -9.81]
tool: [0, 0, 0.650]
joints:
  - type: revolute
    a: 0.150
    alpha: pi/2
    d: 0.900
    theta: 0
    mass: 40.0
    com: [-0.075, -0.20, 0.0]
    inertia: [1.0, 0.8, 1.0, 0, 0, 0]
    rotor_inertia: 3.0
    viscous: 20.0
    coulomb: 10.0
    coulomb_velocity: 0.01
  - type: revolute
    a: 0.650
    alpha: 0
    d: 0
    theta: 0
    mass: 30.0
    com: [-0.325, 0.0, 0.05]
    inertia: [0.2, 1.2, 1.2, 0, 0, 0]
    rotor_inertia: 3.0
    viscous: 20.0
    coulomb: 10.0
    coulomb_velocity: 0.01
  - type: revolute
    a: 0.100
    alpha: pi/2
    d: 0
    theta: 0
    mass: 25.0
    com: [0.0, 0.0, 0.25]
    inertia: [0.8, 0.8, 0.15, 0, 0, 0]
    rotor_inertia: 1.5
    viscous: 10.0
    coulomb: 5.0
    coulomb_velocity: 0.01
