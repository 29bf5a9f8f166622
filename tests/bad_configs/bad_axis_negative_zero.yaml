# expect-key: sweep.robots.0.q_deg.1.1
# expect-text: duplicate of entry 0
name: bad
sweep: {robots.0.q_deg.1: [0.0, -0.0]}
systems:
  s:
    robots:
      - links: {length: [1, 1], mass: [1, 1]}
        q_deg: [90, -90]
        contact: {point: [-0.5, 0.0], normal_deg: 0, mu: 0.5}
      - links: {length: [1, 1], mass: [1, 1]}
        q_deg: [90, 90]
        contact: {point: [0.5, 0.0], normal_deg: 180, mu: 0.5}
