# Universal Robots UR5 from its published URDF (ur5.urdf beside this file, from
# example-robot-data): the chain from the root to the tool flange tool0. The URDF gives no
# friction and no motor inertia; none is added here (give them under joints: by name).
name: ur5
urdf: ur5.urdf
tip: tool0
gravity: [0, 0, -9.81]
