# The paper's task (section 6) on a 6-joint arm generated from a URDF, the Universal Robots
# UR5 (shipped model: modelgen/robots/ur5.yaml, the published URDF, tool point the flange
# tool0): adaptive law (24)-(26) with the paper's gains, true k = 5000 N/m against
# theta_hat(0) = 1e-4 m/N, and the full-pose task with the flange pointing straight down,
# R_d = Rz(-pi/2) Rx(pi). With six joints and a six-dimensional task there is no null space.
# Start point, plane height and seed (elbow up, wrist down) are this project's choices.
robot: ur5
task:
  orientation: full
environment:
  normal: [0, 0, 1]
  rest_point: [0, 0, 0.29]
  stiffness: 5000
start:
  point: [0.45, 0.0, 0.35]
  rpy: [3.141592653589793, 0, -1.5707963267948966]
  seed: [0, -1.5708, 1.5708, -1.5708, -1.5708, 0]
motion:
  displacement: [0, 0.2, -0.125]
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
simulation:
  Ts: 0.001
  duration: 10.0
