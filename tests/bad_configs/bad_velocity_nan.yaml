# expect-key: systems.s.object.velocity.2
# expect-text: not finite
name: bad
systems:
  s:
    object: {mass: 1.0, inertia: 0.2, velocity: [0.0, 0.0, .nan]}
    robots:
      - links: {length: [1, 1], mass: [1, 1]}
        q_deg: [90, -90]
        contact: {point: [-0.5, 0.0], normal_deg: 0, mu: 0.5}
      - links: {length: [1, 1], mass: [1, 1]}
        q_deg: [90, 90]
        contact: {point: [0.5, 0.0], normal_deg: 180, mu: 0.5}
