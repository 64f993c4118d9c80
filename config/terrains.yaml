# Terrains, as data. Every terrain is a ground plane at z = 0 plus static boxes (rocks) with a flat top,
# rotated about z only, so the height query h(x, y) is exact. Sizes in metres; the snake starts along x
# at y = 0 and the goal direction is +y.
schema: snake_atomic/terrains@1
terrains:
  flat:
    description: Flat ground, no obstacles.
    kind: flat
  step:
    description: A single step across the whole field, its near edge laterally forward of the snake.
    kind: step
    y_edge: 0.20        # near edge of the step
    height: 0.03        # step height (a bit more than one body radius)
    depth: 2.0          # extent in +y
    width: 3.0          # extent in x, centred on x = 0
  big_rock:
    description: One large rock laterally forward of the snake's middle.
    kind: rocks
    rocks:
      - {x: 0.0, y: 0.30, size_x: 0.30, size_y: 0.20, height: 0.06, yaw: 0.0}
  rubble:
    description: A seeded random rubble field; the same seed gives the same field on every machine.
    kind: rubble
    count: 40           # number of rocks
    x_range: [-0.8, 0.8]
    y_range: [0.12, 2.5]  # rocks start clear of the snake's start zone
    size_range: [0.04, 0.18]   # edge length of a rock's footprint (x and y drawn independently)
    height_range: [0.01, 0.05]
    min_spacing: 0.05   # minimum centre-to-centre distance between rocks
    max_tries: 2000     # rejection-sampling budget
  rubble_long:
    description: Rubble over the whole run (issue 30) - the rubble terrain's density and rocks, to y = 7 m, past where a 60-action plan ends (about 5 m), so that no part of a distance is flat ground.
    kind: rubble
    count: 115          # the rubble terrain's density (40 rocks over 2.4 m of y) over 6.9 m
    x_range: [-0.8, 0.8]
    y_range: [0.12, 7.0]
    size_range: [0.04, 0.18]
    height_range: [0.01, 0.05]   # up to the body's height (2 x half_width = 0.05 m)
    min_spacing: 0.05
    max_tries: 6000
