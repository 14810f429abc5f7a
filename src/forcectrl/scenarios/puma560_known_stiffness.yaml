# The paper's task (section 6) on the whole Puma 560: known-stiffness law (15)-(16), k_hat =
# 10000 N/m against the true k = 5000 N/m (the paper's Fig. 1), and the full-pose task:
# the tool (the wrist centre, the consensus model has d6 = 0) keeps pointing straight down,
# R_d = Rx(pi). Start point, plane height and seed are this project's choices: the arm starts
# elbow up with q5 = 2.14 rad, away from the wrist singularity q5 = 0.
robot: puma560
task:
  orientation: full
environment:
  normal: [0, 0, 1]
  rest_point: [0, 0, -0.26]
  stiffness: 5000
start:
  point: [0.50, -0.125, -0.20]
  rpy: [3.141592653589793, 0, 0]
  seed: [0.05, -1.29, 0.29, 3.14, 2.14, 0.05]
motion:
  displacement: [0, 0.25, -0.125]
  duration: 6.0
force:
  peak: [0, 0, -40]
  teeth: 2
  contact_threshold: 1.0
controller:
  law: known_stiffness
  k_hat: 10000
  kP: 2500
  kD: 90
  lambda1: 180
  lambda2: 30
  kP_o: 4050  # e_O'' + kD_o e_O' + (kP_o / 2) e_O = 0: a double pole at -45
  kD_o: 90
simulation:
  Ts: 0.001
  duration: 10.0
