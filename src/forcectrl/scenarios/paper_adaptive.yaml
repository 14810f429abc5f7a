# The paper's second experiment (section 6, Fig. 2): adaptive law (24)-(26), same task,
# theta_hat(0) = 1e-4 m/N (= 1/k_hat with k_hat = 10000 N/m), true k = 5000 N/m.
# The start point and the plane height are this project's choices (the paper gives
# displacements only).
robot: smart3
environment:
  normal: [0, 0, 1]
  rest_point: [0, 0, 0.74]
  stiffness: 5000
start:
  point: [0.80, -0.125, 0.80]
  seed: [-0.155, 0.895, -0.653]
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
simulation:
  Ts: 0.001
  duration: 10.0
