# expect-key: report.figure
# expect-text: unknown key
name: bad
systems:
  s:
    robots:
      - links: {length: [1, 1], mass: [1, 1]}
        q_deg: [90, -90]
        contact: {point: [-0.5, 0.0], normal_deg: 0, mu: 0.5}
      - links: {length: [1, 1], mass: [1, 1]}
        q_deg: [90, 90]
        contact: {point: [0.5, 0.0], normal_deg: 180, mu: 0.5}
report:
  figure:
    - {id: "Fig. 1", system: s}
