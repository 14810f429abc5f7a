# planar2r: the textbook planar two-link arm (Siciliano, Sciavicco, Villani, Oriolo,
# "Robotics: Modelling, Planning and Control", sec. 7.3.2), moving in the vertical
# x-y plane of the base frame with gravity along -y. Uniform-ish links: link i has
# length a_i, mass m_i, centre of mass at distance l_i from joint i (com is given in
# the link frame, which sits at the far end of the link, hence com_x = l_i - a_i),
# and inertia I_i about the axis parallel to z through its centre of mass.
# The test suite checks the generated B, C, g against the closed-form expressions.
name: planar2r
convention: standard
gravity: [0, -9.81, 0]
tool: [0, 0, 0]
joints:
  - type: revolute
    a: 1.0
    alpha: 0
    d: 0
    theta: 0
    mass: 2.0
    com: [-0.5, 0, 0]
    inertia: [0.01, 0.17, 0.17, 0, 0, 0]
    rotor_inertia: 0.05
    viscous: 1.0
    coulomb: 0.5
    coulomb_velocity: 0.01
  - type: revolute
    a: 0.8
    alpha: 0
    d: 0
    theta: 0
    mass: 1.5
    com: [-0.4, 0, 0]
    inertia: [0.01, 0.08, 0.08, 0, 0, 0]
    rotor_inertia: 0.02
    viscous: 0.5
    coulomb: 0.2
    coulomb_velocity: 0.01
