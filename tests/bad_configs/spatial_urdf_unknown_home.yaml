# expect-key: systems.s.robots.0.urdf
# expect-text: cannot look up the URDF path
name: bad
systems:
  s:
    space: spatial
    gravity: [0, 0, -9.81]
    object: {mass: 1.0, inertia: [0.004, 0.008, 0.011]}
    policy: optimal_wrench
    robots:
      - urdf: ~nosuchuser-pipeline/arm.urdf
        tip: tool
        q_deg: [0, 30, 60]
        contact: {point: [-0.15, 0, 0], normal: [1, 0, 0], mu: 0.5, cone: circular}
      - urdf: ../urdf/arm3.urdf
        tip: tool
        q_deg: [0, 30, 60]
        base_rpy_deg: [0, 0, 180]
        contact: {point: [0.15, 0, 0], normal: [-1, 0, 0], mu: 0.5}
