# The sweep of issue 15 ("Also"): 1452 two-robot cases with volumes, case-I-like arms.
#   python -m pipeline sweep bench/sweep-1452.yaml --out DIR   (bench: throughput.issue_sweep)
# 11 elbow angles of robot 1 x 11 of robot 2 x 4 friction pairs x 3 policies = 1452 cases.
name: sweep-1452

samples:
  planar: 360
  spatial: 200     # turns the volume on
  sections: 90

parallel:
  workers: 2
  backend: loky
  batch_size: 20

sweep:
  robots.0.q_deg.1: {linspace: [-170, -10, 11]}
  robots.1.q_deg.1: {linspace: [10, 170, 11]}
  mu: [[0.5, 0.5], [0.3, 0.7], [0.1, 0.9], [0.7, 0.3]]
  policy: [class_B, class_C, optimal_wrench]

defaults:
  object: {mass: 1.0, inertia: 0.16666666666666666}
  torque_norm: l2

systems:
  case-I:
    robots:
      - links: {length: [1, 1], mass: [1, 1]}
        q_deg: [90, -90]
        contact: {point: [-0.5, 0.0], normal_deg: 0}
      - links: {length: [1, 1], mass: [1, 1]}
        q_deg: [90, 90]
        contact: {point: [0.5, 0.0], normal_deg: 180}
