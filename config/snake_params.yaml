# Parameters of every snake_atomic node, in the ros__parameters format (`--ros-args --params-file`).
# `snake <node>` and `snake launch` read this file unless --params FILE is given; `--ros-args -p k:=v`
# overrides single values. This file is the one source of the nodes' defaults; each parameter's description,
# range, choices and read-only flag are in schemas/snake_params.schema.json (the nodes declare from both).
/snake/sim_node:
  ros__parameters:
    terrain: flat            # a name of config/terrains.yaml
    seed: 0                  # terrain seed
    config_dir: ""           # "" = the package's config/ folder
    real_time_factor: 1.0    # 1.0 paced to real time, 2.0 twice as fast, 0.0 as fast as possible
    joint_state_rate: 60.0   # Hz of sim time (the control rate: the executor streams one point per state)
    body_pose_rate: 60.0     # Hz of sim time
    marker_rate: 10.0        # Hz of sim time, snake body markers (the terrain is published once, latched)
    pause_lease: 5.0         # s of wall time a sim/pause(true) lasts unless renewed (a dead planner cannot freeze it)
/snake/executor_node:
  ros__parameters:
    use_sim_time: true       # follow the simulator's /clock
    config_dir: ""
    mode: trajectory         # trajectory: one whole action per JointTrajectory (exact at any real_time_factor);
                             # stream: one point per control tick (a robot driver; needs a paced simulator)
    queue_size: 32           # ids waiting; more are dropped (action_status "dropped")
    joint_state_timeout: 1.0 # s of wall time without joint_states: stop, hold, say so
/snake/planner_node:
  ros__parameters:
    use_sim_time: true
    algorithm: beam          # exhaustive | greedy | tiered | beam | gait (snake_planner_node.core.search)
    depth: 6                 # actions per plan
    tier: 3                  # tier depth of tiered search (and replanning period in receding-horizon mode)
    beam: 5                  # actions kept per node by the ranker (beam search)
    explore: 0               # beam slots per node given to seeded random picks (as config/planner.yaml's search)
    ranker: svm              # all | random | oracle | svm (svm: the model below)
    model: ""                # "" = the shipped models/default.npz
    workers: 0               # search worker processes, each with a clone of the simulator (0 = one per core)
    candidates: [-1]         # candidate action ids ([-1] = all 35)
    prune: true              # the paper's pruning heuristics
    backend: local           # local (process pool) | ray | inline (in the planner process)
    receding_horizon: false  # replan from a fresh snapshot after every tier
    lookahead: true          # queue the next id when the previous starts: back to back, as the search simulated
    pause_sim: true          # freeze the sim (sim/pause) from the snapshot until the first action starts
    snapshot_timeout: 10.0   # s to wait for sim/snapshot
    action_timeout: 30.0     # s of wall time to wait for an action's `done`
    wait_for_node: ""        # a node that must subscribe to the planner's topics before a plan starts ("" = none;
                             # snake launch / traverse set recorder_node_io: the bag holds every id from the first)
    wait_for_node_timeout: 60.0  # s of wall time a plan waits for it before failing
