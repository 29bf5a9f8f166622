# expect-key: sweep.robots.2.q_deg.1
# expect-text: path into nothing
name: bad
sweep:
  robots.2.q_deg.1: [-60, -30]
systems:
  s:
    robots:
      - links: {length: [1, 1], mass: [1, 1]}
        q_deg: [90, -90]
        contact: {point: [-0.5, 0.0], normal_deg: 0, mu: 0.5}
      - links: {length: [1, 1], mass: [1, 1]}
        q_deg: [90, 90]
        contact: {point: [0.5, 0.0], normal_deg: 180, mu: 0.5}
