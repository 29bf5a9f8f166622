# Spatial systems (docs/method.md, spatial systems): real arms from example-robot-data carrying a
# box through frictional point contacts, under their URDF effort limits, against gravity.
#   python -m pipeline sweep configs/spatial.yaml          # -> data/spatial/
#   python -m pipeline report data/spatial                 # -> reports/spatial/
# World axes: z up, gravity [0, 0, -9.81] m/s^2; the box's mass centre is the origin. Each arm's
# base sits wherever puts its tip point on its contact point (base_rpy_deg turns it).
#
# two-pandas: two Franka Pandas squeeze a 1.2 kg box along x; the box is held by friction alone,
#   so with mu = 0.2 some elbow angles cannot hold it (status cannot_hold), while larger mu can.
#   Two point contacts lie on one line (the x axis, through the mass centre): no contact force
#   has a moment about it, so the box cannot be spun about x and the angular set is flat
#   (volume_angular 0), a result of the contact model, not an error.
# three-arms: a Panda pushes the box's -x face, a UR5 and an xArm7 push its +x face side by side.
name: spatial

samples:
  planar: 360        # the (ax, ay) circle at az = 0, alpha = 0
  spatial: 256       # a Fibonacci sphere of (ax, ay, az) at alpha = 0 and one of alpha at a = 0
  sections: 0        # not used by spatial systems

parallel:
  workers: 2
  backend: loky
  address: null
  batch_size: 2      # small batches: the cases are slow (the linear and angular volumes)

defaults:
  space: spatial
  gravity: [0.0, 0.0, -9.81]
  torque_norm: l2

systems:
  two-pandas:
    object:
      mass: 1.2
      inertia: [0.012, 0.009, 0.015]     # kg m^2 about the world axes
    policy: optimal_wrench
    mu: [0.5, 0.5]
    robots:
      - urdf: panda
        tip: panda_link8
        tip_offset: [0.0, 0.0, 0.1]      # 10 cm beyond the flange
        base_rpy_deg: [0.0, 0.0, 0.0]
        q_deg: [0.0, -20.0, 0.0, -130.0, 0.0, 110.0, 45.0]
        contact: {point: [-0.15, 0.0, 0.0], normal: [1.0, 0.0, 0.0], cone: circular}
      - urdf: panda
        tip: panda_link8
        tip_offset: [0.0, 0.0, 0.1]
        base_rpy_deg: [0.0, 0.0, 180.0]  # facing the first one
        q_deg: [0.0, -20.0, 0.0, -130.0, 0.0, 110.0, 45.0]
        contact: {point: [0.15, 0.0, 0.0], normal: [-1.0, 0.0, 0.0], cone: circular}
    sweep:
      mu: [[0.2, 0.2], [0.4, 0.4], [0.6, 0.6], [0.8, 0.8]]
      robots.0.q_deg.3: [-160.0, -130.0, -100.0, -70.0]   # the first Panda's elbow (joint 4)

  three-arms:
    object:
      mass: 1.5
      inertia: [0.01625, 0.01625, 0.0225]   # a 0.3 x 0.3 x 0.2 m box of 1.5 kg
    robots:
      - urdf: panda
        tip: panda_link8
        tip_offset: [0.0, 0.0, 0.1]
        q_deg: [0.0, -20.0, 0.0, -130.0, 0.0, 110.0, 45.0]
        contact: {point: [-0.15, 0.0, 0.0], normal: [1.0, 0.0, 0.0], mu: 0.5}
      - urdf: ur5
        tip: tool0
        base_rpy_deg: [0.0, 0.0, 145.0]
        q_deg: [0.0, -60.0, 90.0, -30.0, 90.0, 0.0]
        contact: {point: [0.15, -0.08, 0.0], normal: [-1.0, 0.0, 0.0], mu: 0.5}
      - urdf: xarm7
        tip: link_eef
        base_rpy_deg: [0.0, 0.0, 215.0]
        q_deg: [0.0, 30.0, 0.0, 60.0, 0.0, 30.0, 0.0]
        contact: {point: [0.15, 0.08, 0.0], normal: [-1.0, 0.0, 0.0], mu: 0.5,
                  cone: {pyramid: 4}}   # a four-sided pyramid inside the friction cone
    sweep:
      policy: [optimal_force, optimal_wrench]
