# puma3: the first three joints of the Unimation Puma 560 (see puma560.yaml); no tool offset.
#
# Kinematic and inertial data: the 'consensus' set of P. Corke and B. Armstrong-Helouvry,
# "A search for consensus among model parameters reported for the PUMA 560 robot",
# ICRA 1994 (params of 8/95), as in Peter Corke's Robotics Toolbox (mdl_puma560), standard DH.
# Inertias are about the centre of mass, link-frame axes. Two tensors are corrected, see below.
#
# Motor-side data of the toolbox (Jm, viscous B, Coulomb Tc) are reflected to the joint with
# the gear ratio G: rotor_inertia = G^2 Jm, viscous = G^2 B, coulomb = |G| Tc. The toolbox
# splits Coulomb friction by direction (Tc+, Tc-); this schema has one symmetric level, and
# the value shipped is the mean magnitude |G| (Tc+ - Tc-) / 2. coulomb_velocity is this
# project's choice (0.01 rad/s).
name: puma3
convention: standard
gravity: [0, 0, -9.81]
tool: [0, 0, 0]
joints:
  # link 1: published I = diag(0, 0.35, 0): not a rigid-body tensor (Ixx + Izz < Iyy). Only Iyy acts
  # (joint 1 turns about y1 since alpha1 = pi/2), so any physical tensor with Iyy = 0.35
  # gives the same dynamics: diag(0.175, 0.35, 0.175).
  - type: revolute
    a: 0
    alpha: pi/2
    d: 0
    theta: 0
    mass: 0.0
    com: [0, 0, 0]
    inertia: [0.175, 0.35, 0.175, 0, 0, 0]
    rotor_inertia: 0.78403
    viscous: 5.80182
    coulomb: 25.9836
    coulomb_velocity: 0.01
  - type: revolute
    a: 0.4318
    alpha: 0
    d: 0
    theta: 0
    mass: 17.4
    com: [-0.3638, 0.006, 0.2275]
    inertia: [0.13, 0.524, 0.539, 0, 0, 0]
    rotor_inertia: 2.32481
    viscous: 9.49687
    coulomb: 10.6198
    coulomb_velocity: 0.01
  # link 3: published I = diag(0.066, 0.086, 0.0125) breaks the triangle inequality too
  # (0.066 + 0.0125 < 0.086) and, unlike link 1, all three moments act. Ixx is raised to
  # 0.0735 (= Iyy - Izz, the nearest physical tensor keeping Iyy and the small Izz of a
  # slender forearm): this is a deliberate change of the published data.
  - type: revolute
    a: 0.0203
    alpha: -pi/2
    d: 0.15005
    theta: 0
    mass: 4.8
    com: [-0.0203, -0.0141, 0.07]
    inertia: [0.0735, 0.086, 0.0125, 0, 0, 0]
    rotor_inertia: 0.576873
    viscous: 3.98043
    coulomb: 6.3642
    coulomb_velocity: 0.01
