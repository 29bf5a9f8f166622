# expect-key: systems.s.robots
# expect-text: fewer than two robots
name: bad
systems:
  s:
    policy: optimal_wrench
    robots:
      - links: {length: [1, 1], mass: [1, 1]}
        q_deg: [90, -90]
        contact: {point: [-0.5, 0.0], normal_deg: 0, mu: 0.5}
