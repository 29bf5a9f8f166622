# expect-key: <top>
# expect-text: YAML syntax error at line
name: bad
systems:
  s:
    robots: [
      {links: {length: [1, 1], mass: [1, 1]}
