# expect-key: systems.s.robots
# expect-text: exactly 2 robots
name: bad
systems:
  s:
    policy: class_B
    robots:
      - links: {length: [1, 1], mass: [1, 1]}
        q_deg: [90, -90]
        contact: {point: [-0.5, 0.0], normal_deg: 0, mu: 0.5}
      - links: {length: [1, 1], mass: [1, 1]}
        q_deg: [90, 90]
        contact: {point: [0.5, 0.0], normal_deg: 180, mu: 0.5}
      - links: {length: [1, 1], mass: [1, 1]}
        q_deg: [0, 90]
        contact: {point: [0.0, 0.5], normal_deg: 270, mu: 0.5}
