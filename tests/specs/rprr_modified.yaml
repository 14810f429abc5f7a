# Test arm (not shipped): modified DH (Craig), a prismatic joint, joint offsets, twists that
# are not multiples of pi/2, products of inertia and gravity along an oblique direction.
name: rprr_modified
convention: modified
gravity: [0.8, -1.2, -9.6]
tool: [0.05, -0.02, 0.12]
tool_rpy: [0.3, -0.7, 1.2]           # the tool frame turned (tested against Pinocchio)
joints:
  - type: revolute
    a: 0
    alpha: 0
    d: 0.3
    theta: 0.2
    mass: 3.0
    com: [0.01, 0.02, -0.1]
    inertia: [0.05, 0.06, 0.04, 0.002, -0.001, 0.003]
    rotor_inertia: 0.1
    viscous: 2.0
    coulomb: 1.0
  - type: prismatic
    a: 0.1
    alpha: -pi/2
    d: 0.25
    theta: pi/6
    mass: 2.0
    com: [0.0, 0.05, 0.1]
    inertia: [0.03, 0.02, 0.025, 0.0, 0.001, -0.002]
    rotor_inertia: 0.5
    viscous: 10.0
  - type: revolute
    a: 0.4
    alpha: 0.3
    d: 0.05
    theta: -0.4
    mass: 1.5
    com: [0.2, 0.0, 0.01]
    inertia: [0.004, 0.02, 0.021, 0.001, 0.0, 0.0]
    rotor_inertia: 0.05
  - type: revolute
    a: 0.3
    alpha: pi/2
    d: 0
    theta: 0
    mass: 0.8
    com: [0.0, 0.0, 0.05]
    inertia: [0.002, 0.002, 0.001, 0, 0, 0]
