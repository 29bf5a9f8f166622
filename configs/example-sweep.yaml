# A small posture x friction x mass x policy sweep around the paper's case I.
#   python -m pipeline validate configs/example-sweep.yaml    # 7 x 2 x 2 x 3 = 84 cases
#   python -m pipeline sweep configs/example-sweep.yaml       # -> data/example-sweep/
# The elbow of robot 1 runs from -180 to 0 deg: both ends are straight or folded arms, which
# are singular and show up with status 'singular' in the cases table.
name: example-sweep

samples:
  planar: 360
  spatial: 0       # no volume (it is the slow part); set e.g. 642 to get volumes
  sections: 90

parallel:
  workers: 2
  backend: loky    # loky | threading | dask
  batch_size: 20

sweep:
  robots.0.q_deg.1: {linspace: [-180, 0, 7]}    # -180, -150, ..., 0 deg
  mu: [[0.5, 0.5], [0.1, 0.9]]                   # one coefficient per robot
  object.mass: [0.5, 2.0]
  policy: [class_B, class_C, optimal_wrench]

systems:
  two-link:
    object: {mass: 1.0, inertia: 0.16666666666666666}
    robots:
      - links: {length: [1, 1], mass: [1, 1]}
        q_deg: [90, -90]
        contact: {point: [-0.5, 0.0], normal_deg: 0}
      - links: {length: [1, 1], mass: [1, 1], torque_limit: [2, 1]}
        q_deg: [90, 90]
        contact: {point: [0.5, 0.0], normal_deg: 180}
