# expect-key: systems
# expect-text: missing required key
name: bad
samples: {planar: 36}
