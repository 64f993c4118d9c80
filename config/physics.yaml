# Physics settings of every world. Chosen by measurement (bench/physics.py, docs/performance.md):
schema: snake_atomic/physics@1
# Measured by bench/physics.py (docs/performance.md): 32 sidewinding actions on flat ground travel within 3 %
# of the 1/480 s, 50-iteration reference with 1/240 s and 30 iterations, at 20 % less wall time than 50
# iterations; 1/120 s drifts 6 % from the reference, and 15 iterations diverge most on rubble.
time_step: 0.004166666666666667   # s (1/240, PyBullet's default)
solver_iterations: 30
control_rate: 60.0                # Hz; one joint-target update every 4 physics steps
gravity: -9.81
settle_time: 1.0                  # s the snake settles from its spawn clearance before the episode starts
# Sleeping breaks save/restore determinism (bullet3 #3993): always off.
disable_sleeping: true
deterministic_overlapping_pairs: true
# A world whose bodies move faster than this or leave this box has blown up (reported and reset).
blowup:
  max_speed: 20.0                 # m/s
  max_abs_position: 50.0          # m
