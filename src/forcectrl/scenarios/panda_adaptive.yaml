# The paper's task (section 6) on a 7-joint arm, the Franka Emika Panda (shipped model:
# published modified-DH kinematics, ESTIMATED inertias, see modelgen/robots/panda.yaml):
# adaptive law (24)-(26) with the paper's gains, true k = 5000 N/m against theta_hat(0) =
# 1e-4 m/N, and the full-pose task with the flange pointing straight down as in the arm's
# ready pose, R_d = Rz(-pi/4) Rx(pi). The seventh degree of freedom is resolved by the
# dynamically consistent inverse with null-space damping kN. Start point, plane height and
# seed (the ready pose) are this project's choices.
robot: panda
task:
  orientation: full
environment:
  normal: [0, 0, 1]
  rest_point: [0, 0, 0.29]
  stiffness: 5000
start:
  point: [0.45, -0.125, 0.35]
  rpy: [3.141592653589793, 0, -0.7853981633974483]
  seed: [0, -0.785, 0, -2.356, 0, 1.571, 0.785]
motion:
  displacement: [0, 0.25, -0.125]
  duration: 6.0
force:
  peak: [0, 0, -40]
  teeth: 2
  contact_threshold: 1.0
controller:
  law: adaptive
  kP: 2500
  kD: 90
  lambda1: 180
  lambda2: 30
  lambda3: 45
  gamma: 4.0e-5
  theta0: 1.0e-4
  kP_o: 4050  # e_O'' + kD_o e_O' + (kP_o / 2) e_O = 0: a double pole at -45
  kD_o: 90
  kN: 20
simulation:
  Ts: 0.001
  duration: 10.0
