# expect-key: systems.s.gravity.1
# expect-text: YAML reads exponents without a dot as text
name: bad
defaults:
  gravity: [0, -1e1]
systems:
  s:
    robots:
      - links: {length: [1, 1], mass: [1, 1]}
        q_deg: [90, -90]
        contact: {point: [-0.5, 0.0], normal_deg: 0, mu: 0.5}
      - links: {length: [1, 1], mass: [1, 1]}
        q_deg: [90, 90]
        contact: {point: [0.5, 0.0], normal_deg: 180, mu: 0.5}
