# The "real" arm of the worked example (README, "Identification"): examples/tx40/tx40.yaml
# with a 1.2 kg tool on the flange (link 6 heavier, its centre of mass further out), links 2
# and 3 10 % heavier, and motors whose friction is 1.5 times the nominal model's. Its
# simulated motor-side log is what the nominal model is identified from.
name: tx40_arm
convention: modified
gravity: [0, 0, -9.81]
tool: [0, 0, 0.065]                  # the flange, 65 mm beyond the wrist centre
joints:
  - type: revolute                   # 1: base, about the vertical
    a: 0
    alpha: 0
    d: 0
    theta: 0
    mass: 5.0
    com: [0, 0.02, -0.1]
    inertia: [0.06, 0.06, 0.05, 0, 0, 0]
    viscous: 0.5
    coulomb: 1.0
    limits: {lower: -3.14, upper: 3.14, velocity: 3.5, effort: 120}
  - type: revolute                   # 2: shoulder
    a: 0
    alpha: -pi/2
    d: 0
    theta: -pi/2
    mass: 6.6
    com: [0.11, 0, 0.1]
    inertia: [0.03, 0.12, 0.11, 0, 0.004, 0]
    viscous: 0.5
    coulomb: 1.0
    limits: {lower: -2.18, upper: 2.18, velocity: 3.5, effort: 120}
  - type: revolute                   # 3: elbow
    a: 0.225
    alpha: 0
    d: 0.035
    theta: pi/2
    mass: 3.85
    com: [0.0, -0.01, 0.02]
    inertia: [0.03, 0.03, 0.012, 0, 0, 0.001]
    viscous: 0.3
    coulomb: 0.8
    limits: {lower: -2.4, upper: 2.4, velocity: 4.0, effort: 60}
  - type: revolute                   # 4: forearm roll
    a: 0
    alpha: pi/2
    d: 0.225
    theta: 0
    mass: 2.5
    com: [0, 0.0, -0.08]
    inertia: [0.02, 0.02, 0.004, 0, 0, 0]
    viscous: 0.1
    coulomb: 0.3
    limits: {lower: -4.7, upper: 4.7, velocity: 7.0, effort: 20}
  - type: revolute                   # 5: wrist pitch
    a: 0
    alpha: -pi/2
    d: 0
    theta: 0
    mass: 0.8
    com: [0, -0.01, 0.0]
    inertia: [0.0015, 0.001, 0.0015, 0, 0, 0]
    viscous: 0.05
    coulomb: 0.2
    limits: {lower: -2.0, upper: 2.1, velocity: 7.0, effort: 15}
  - type: revolute                   # 6: flange roll
    a: 0
    alpha: pi/2
    d: 0
    theta: 0
    mass: 1.5
    com: [0, 0, 0.09]
    inertia: [0.002, 0.002, 0.0008, 0, 0, 0]
    viscous: 0.02
    coulomb: 0.1
    limits: {lower: -4.7, upper: 4.7, velocity: 12.0, effort: 8}
transmission:
  ratios: [32, 32, 45, 48, 45, 32]
  coupling:
    - {motor: 6, joint: 5, ratio: 32}  # the coupled wrist: q_m6 = 32 q5 + 32 q6
  motor_inertia: [3.0e-4, 3.0e-4, 1.4e-4, 3.3e-5, 2.2e-5, 1.1e-5]   # kg m^2, motor side
  motor_viscous: [3.0e-3, 3.0e-3, 1.5e-3, 1.5e-4, 1.5e-4, 7.5e-5]   # N m s/rad
  motor_coulomb: [0.12, 0.12, 0.075, 0.03, 0.03, 0.015]              # N m
  motor_speed_limit: [300, 300, 300, 300, 300, 300]                # rad/s, motor side
