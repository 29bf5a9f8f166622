# expect-key: systems.s.object.inertia
# expect-text: write 1.0e-3
name: bad
systems:
  s:
    object: {mass: 1.0, inertia: 1e-3}
    robots:
      - links: {length: [1, 1], mass: [1, 1]}
        q_deg: [90, -90]
        contact: {point: [-0.5, 0.0], normal_deg: 0, mu: 0.5}
      - links: {length: [1, 1], mass: [1, 1]}
        q_deg: [90, 90]
        contact: {point: [0.5, 0.0], normal_deg: 180, mu: 0.5}
