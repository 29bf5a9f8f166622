# The paper's three case studies (docs/method.md section 7), under every policy.
#   python -m pipeline validate configs/paper.yaml
#   python -m pipeline sweep configs/paper.yaml          # -> data/paper/
name: paper

samples:
  planar: 720      # d_k = (cos t_k, sin t_k, 0), t_k = 360 k / 720 deg
  spatial: 642     # Fibonacci-sphere directions in (ax, ay, alpha); also turns the volume on
  sections: 360    # (cos t, 0, sin t) and (0, cos t, sin t): the two alpha planes

parallel:
  workers: 2
  backend: loky
  address: null
  batch_size: 5    # 35 cases; small batches keep both workers busy (volumes are slow)

# Global axes: every system gets the cartesian product mu x policy, unless it overrides an
# axis in its own `sweep:` section (case-III: one friction pair only).
sweep:
  mu: [[0.5, 0.5], [0.3, 0.7], [0.1, 0.9]]
  policy: [class_B, class_C, optimal_force, optimal_wrench, min_squeeze]

defaults:
  object: {mass: 1.0, inertia: 0.16666666666666666}   # unit square, side l0 = 1
  torque_norm: l2
  class_b_pusher: best
  class_b_squeeze: contact_line

# Links: l = 1, m = 1, uniform rods (com = l/2, inertia = m l^2 / 12), taumax = 1.
x-links:
  two: &two_links {length: [1, 1], mass: [1, 1]}
  three: &three_links {length: [1, 1, 1], mass: [1, 1, 1]}

systems:
  case-I:          # 2-link arms, insufficient DOF
    robots:
      - links: *two_links
        q_deg: [90, -90]
        contact: {point: [-0.5, 0.0], normal_deg: 0}
      - links: *two_links
        q_deg: [90, 90]
        contact: {point: [0.5, 0.0], normal_deg: 180}
  case-II:         # 3-link arms, proper DOF
    robots:
      - links: *three_links
        q_deg: [90, -45, -45]
        contact: {point: [-0.5, 0.0], normal_deg: 0}
      - links: *three_links
        q_deg: [90, 45, 45]
        contact: {point: [0.5, 0.0], normal_deg: 180}
  case-III:        # 3-link arms, general: robot 1's last link meets the object at 45 deg
    sweep:
      mu: [[0.5, 0.5]]
    robots: &case_III_robots
      - links: *three_links
        q_deg: [90, -90, 45]
        contact: {point: [-0.5, 0.0], normal_deg: 45}
      - links: *three_links
        q_deg: [90, 45, 45]
        contact: {point: [0.5, 0.0], normal_deg: 180}
  # Case III with the class-B squeeze along the other robot's normal (docs/method.md section 5):
  # the reading under which both robots can be class-B pushers in region P1P2. Pushers 1 and
  # 2 alone give the two class-B boundaries; best is their pointwise larger radius.
  case-III-normal-squeeze:
    class_b_squeeze: normal
    sweep:
      mu: [[0.5, 0.5]]
      policy: [class_B]
      class_b_pusher: [best, "1", "2"]
    robots: *case_III_robots

report:
  figures:
    - {id: "Fig. 11a", system: case-I, policy: class_B, mu: [0.5, 0.5]}
    - {id: "Fig. 11b", system: case-I, policy: class_B, mu: [0.3, 0.7]}
    - {id: "Fig. 12a", system: case-I, policy: class_C, mu: [0.5, 0.5]}
    - {id: "Fig. 12b", system: case-I, policy: class_C, mu: [0.1, 0.9]}
    - {id: "Fig. 14a", system: case-II, policy: class_B, mu: [0.5, 0.5]}
    - {id: "Fig. 14b", system: case-II, policy: class_B, mu: [0.3, 0.7]}
    - {id: "Fig. 15a", system: case-II, policy: class_C, mu: [0.5, 0.5]}
    - {id: "Fig. 15b", system: case-II, policy: class_C, mu: [0.1, 0.9]}
    - {id: "Fig. 17", system: case-III, policy: class_B, mu: [0.5, 0.5]}
    - {id: "Fig. 18", system: case-III, policy: class_C, mu: [0.5, 0.5]}
    - {id: "Fig. 17 (normal squeeze)", system: case-III-normal-squeeze, policy: class_B, class_b_pusher: best, mu: [0.5, 0.5]}
