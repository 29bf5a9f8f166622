# The paper's case studies I and II in a vertical plane (docs/method.md section 10): gravity on
# the object and the links, swept over its direction, and the object spinning.
#   python -m pipeline sweep configs/vertical.yaml          # -> data/vertical/
#   python -m pipeline report data/vertical                 # -> reports/vertical/
# Torque limits (N m) are large enough to hold the object in every gravity direction swept;
# the object is lighter than in the paper (0.5 kg) and the arms keep unit rods.
name: vertical

samples:
  planar: 360
  spatial: 0         # no volumes: the biased volume is a slow tensor quadrature
  sections: 0

parallel:
  workers: 2
  backend: loky
  address: null
  batch_size: 10

# gravity: 9.81 m/s^2 pointing down (-90 deg), tilted by 30 and 60 deg either way, and none;
# spin omega (rad/s) of the object about its mass centre
sweep:
  gravity:
    - [0.0, 0.0]
    - [0.0, -9.81]
    - [4.905, -8.495709211]
    - [-4.905, -8.495709211]
    - [8.495709211, -4.905]
    - [-8.495709211, -4.905]
  object.velocity.2: [0.0, 2.0]
  policy: [class_B, class_C, optimal_force, optimal_wrench, min_squeeze]

defaults:
  object: {mass: 0.5, inertia: 0.08333333333333333, velocity: [0.0, 0.0, 0.0]}
  gravity: [0.0, 0.0]
  torque_norm: l2
  class_b_pusher: best
  class_b_squeeze: contact_line
  mu: [0.5, 0.5]

x-links:
  two: &two_links {length: [1, 1], mass: [1, 1], torque_limit: [40, 25]}
  three: &three_links {length: [1, 1, 1], mass: [1, 1, 1], torque_limit: [60, 40, 20]}

systems:
  case-I:
    robots:
      - links: *two_links
        q_deg: [90, -90]
        contact: {point: [-0.5, 0.0], normal_deg: 0}
      - links: *two_links
        q_deg: [90, 90]
        contact: {point: [0.5, 0.0], normal_deg: 180}
  case-II:
    robots:
      - links: *three_links
        q_deg: [90, -45, -45]
        contact: {point: [-0.5, 0.0], normal_deg: 0}
      - links: *three_links
        q_deg: [90, 45, 45]
        contact: {point: [0.5, 0.0], normal_deg: 180}
