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
    # A robot that is not the model (config/reality_gaps.yaml; `snake traverse --gap` sets them): what the robot's
    # commands and measurements go through. The planner's sim/snapshot stays exact; a twin sees the measurements.
    command_latency_ticks: [0, 0]  # each trajectory reaches the robot this many control ticks late, drawn in [low, high]
    joint_state_noise: 0.0   # rad, sigma of Gaussian noise on the published joint angles
    body_pose_noise: 0.0     # m, sigma of Gaussian noise on the published body positions
    gap_seed: 0              # seed of the latency draws and the noise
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
    search: beam             # exhaustive | greedy | tiered | beam | gait (snake_planner_node.core.search)
    depth: 6                 # actions per plan
    tier: 3                  # tier depth of tiered search (and replanning period in receding-horizon mode)
    beam: 5                  # actions kept per node by the ranker (beam search)
    explore: 0               # beam slots per node given to seeded random picks (as config/planner.yaml's search)
    explore_pool: 0          # beam: the explore picks come from the ranker's top explore_pool (0: all candidates)
    root_beam: 0             # beam: actions kept at each tier root's first level (0: beam)
    leaf_beam: 0             # beam: children kept per node at a tier's last level below its first (0: beam)
    stall_root_beam: 35      # beam: a tier that stalls widens its first level to this many actions (0: never)
    stall_gain: 0.01         # a tier stalls when its best node's reward is less than this above its root's
    backtrack_fallback: true # a tier whose every branch was pruned as backtracking is searched again without that rule
    by_category: false       # beam: the ranker's best of each action category first
    ranker: svm              # all | random | oracle | svm (svm: the model below)
    ranker_seed: 0           # seed of the random ranker and of the explore picks
    oracle_lookahead: 0      # oracle ranker: actions looked at past each candidate (0: the reward after it)
    model: ""                # "" = the shipped models/default.npz
    workers: 0               # search worker processes, each with a clone of the simulator (0 = one per core)
    candidates: [-1]         # candidate action ids ([-1] = all 35)
    prune: true              # the paper's pruning heuristics
    backend: local           # local (process pool) | ray | inline (in the planner process)
    receding_horizon: false  # replan from a fresh snapshot after every tier
    lookahead: true          # queue the next id when the previous starts: back to back, as the search simulated
    pause_sim: true          # freeze the sim (sim/pause) from the snapshot until the first action starts
    snapshot_timeout: 10.0   # s to wait for sim/snapshot
    snapshot_service: sim/snapshot  # the clone service of the round's root: sim/snapshot (the robot's simulator, exact)
                             # or twin/snapshot (twin_node: the package's model at the robot's measured state)
    plan_while_moving: 0.0   # m; > 0 (receding horizon): search round k+1 from round k's predicted end while round k
                             # runs, run it when the measured bodies end within this of the prediction (0 = off)
    commit_actions: 0        # receding horizon: run only the first K actions of each round's search (0 = all of it)
    action_timeout: 30.0     # s of wall time to wait for an action's `done`
    wait_for_node: ""        # a node that must subscribe to the planner's topics before a plan starts ("" = none;
                             # snake launch / traverse set recorder_node_io: the bag holds every id from the first)
    wait_for_node_timeout: 60.0  # s of wall time a plan waits for it before failing
/snake/twin_node:
  ros__parameters:
    use_sim_time: true       # stamps and staleness on the simulator's /clock (false on a physical robot: wall time)
    config_dir: ""           # the planner's model: "" = the package's config/ folder (never the robot's gap overlay)
    terrain: flat            # the field the planner knows (a name of config/terrains.yaml)
    seed: 0                  # terrain seed
    max_age: 0.5             # s: joint_states or body_poses older than this at the snapshot fail it (stale)
    tolerance: 0.03          # m: a body farther than this from where the other bodies and the joint angles put it fails it
    velocities: zero         # zero | estimate (finite differences of the last two measurements; noisy: see docs/ros_graph.md)
