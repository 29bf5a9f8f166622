# expect-key: sweep.robots.².q_deg.0
# expect-text: is not an index of robots
name: bad
sweep: {robots.².q_deg.0: [1, 2]}
systems:
  s:
    robots:
      - links: {length: [1, 1], mass: [1, 1]}
        q_deg: [90, -90]
        contact: {point: [-0.5, 0.0], normal_deg: 0, mu: 0.5}
      - links: {length: [1, 1], mass: [1, 1]}
        q_deg: [90, 90]
        contact: {point: [0.5, 0.0], normal_deg: 180, mu: 0.5}
