# Reality gaps as data: named overlays that make the *robot* (the executing simulator) differ from the
# planner's model. `snake traverse --gap NAME` runs the robot with one of them while the planner and the twin
# keep the package's model (snake_sim_node/core/gaps.py). Each gap sets only what it changes; a factor of 1
# and an offset of 0 change nothing.
schema: snake_atomic/reality_gaps@1
seed: 0                        # seed of the random parts (latency draws, measurement noise)
gaps:
  friction_low:
    description: lateral friction of every contact -25 %
    friction_scale: 0.75
  friction_high:
    description: lateral friction of every contact +25 %
    friction_scale: 1.25
  mass_heavy:
    description: body and bracket masses +20 %
    mass_scale: 1.2
  motors_weak:
    description: motor force (max torque) -30 %
    torque_scale: 0.7
  latency:
    description: every action's command arrives 1 or 2 control ticks late (its first set-points skipped)
    latency_ticks: [1, 2]
  noise:
    description: measurement noise, joint angles sigma 0.01 rad and body positions sigma 5 mm
    joint_noise: 0.01
    pose_noise: 0.005
  terrain_unknown:
    description: every rock 1 cm taller than the map the planner has
    rock_height_offset: 0.01
  combined:
    description: all of the above at once (friction -25 %)
    friction_scale: 0.75
    mass_scale: 1.2
    torque_scale: 0.7
    latency_ticks: [1, 2]
    joint_noise: 0.01
    pose_noise: 0.005
    rock_height_offset: 0.01
