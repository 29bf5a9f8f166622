# expect-key: systems.s.gravity
# expect-text: a list of 2 numbers (gx, gy) in m/s^2
name: bad
systems:
  s:
    gravity: [0.0, -9.81, 0.0]
    robots:
      - links: {length: [1, 1], mass: [1, 1]}
        q_deg: [90, -90]
        contact: {point: [-0.5, 0.0], normal_deg: 0, mu: 0.5}
      - links: {length: [1, 1], mass: [1, 1]}
        q_deg: [90, 90]
        contact: {point: [0.5, 0.0], normal_deg: 180, mu: 0.5}
