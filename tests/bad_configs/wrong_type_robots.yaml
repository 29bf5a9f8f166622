# expect-key: systems.s.robots
# expect-text: list of robots
name: bad
systems:
  s:
    robots: {links: {length: [1, 1], mass: [1, 1]}}
