# Search settings of `snake plan` and the planner node, as data (snake_planner_node/core/search/).
schema: snake_atomic/planner@1
search:
  search: tiered        # exhaustive | greedy | tiered | beam | gait
  depth: 6              # actions in the plan (d)
  tier: 3               # d_tier of tiered and beam search; d must be a multiple of it
  beam: 5               # n_reduced of beam search: actions the ranker lets through at each expanded node
  explore: 0            # beam: slots per node given to seeded random picks (the ranker fills beam - explore);
                        # 0 with the hinge-reward model: on validation fields 1190 / 1191 its five best went
                        # 4.43 / 4.11 m, with 2 random picks 3.51 / 5.12 m, a wash; 0 keeps the beam the model's
                        # (docs/results.md; 2 helped the paper-reward model)
  explore_pool: 0       # beam: explore picks come from the ranker's top explore_pool (0: from all candidates)
  root_beam: null       # beam: actions kept at each tier root's first level (null: beam)
  leaf_beam: null       # beam: children kept per node at a tier's last level below its first (null: beam); the
                        # last level is most of a tier's simulations (125 of beam 5's 5 + 25 + 125 at tier 3)
  stall_root_beam: 35   # beam: the first level of a tier that stalls (below) goes on to this many actions, in
                        # the ranker's order (at most all; 0 or null: never): a way out of a trap against a rock
                        # (held-out field 9093: 0.41 m without, 5.03 m with; docs/results.md)
  stall_gain: 0.01      # a tier stalls when its best node's reward is less than this above its root's
  backtrack_fallback: true  # a tier whose every branch was pruned as backtracking (each first action slid the snake
                        # back > pruning.backtrack_distance) is searched again without that rule, coil and
                        # infeasible pruning kept: on validation field 1192 every one of the 35 actions slid back
                        # 5-18 cm from a state two actions could leave (+3.9 cm), and the plan used to end there
  by_category: false    # beam: the ranker's best action of each action category first, then the second ...
  ranker: all           # all | random | oracle | svm
  ranker_seed: 0        # seed of the random ranker
  oracle_lookahead: 0   # oracle ranker: a candidate's value is the best reward within this many more actions after
                        # it (every continuation simulated, at most to the tier's end; 0: the reward after it)
  model: null           # SVM model file (ranker svm)
  workers: 0            # worker processes; 0 = one per core
  backend: local        # local (process pool) | ray
  ray_address: null     # null: start a local Ray instance in-process
  prune: true           # the pruning heuristics of the paper (section III-C); false gives the full trees
  leaf_batch: 2         # depth-1 subtrees per work unit (greedy tiers): 35 actions make 18 balanced units
ray:
  object_store_memory: 100000000   # bytes; the search moves only small messages
  start_timeout_s: 60.0            # bound on starting / connecting to Ray and its actors
  connect_probe_timeout_s: 3.0     # TCP probe of --ray-address before Ray is asked to connect
# The open-loop baseline a user would pick instead: CMU's gait-equation sidewinding,
# angle_n(t) = offset + A sin(wS n - direction * wT t + delta), pitch on even modules, yaw on odd ones,
# with the published parameters (A 0.6 / 0.6, wS 0.5, wT 5, delta pi/4), streamed as joint targets.
gait_baseline:
  pitch: {amplitude: 0.6, offset: 0.0}
  yaw: {amplitude: 0.6, offset: 0.0}
  spatial_frequency: 0.5
  temporal_frequency: 5.0
  phase_offset: 0.7853981633974483
  direction: -1         # the sign of the travelling wave that moves the snake toward +y (measured)
# What `snake plan` and `snake traverse` print and refuse before a search (snake_cli.common.check_cost):
# a true upper bound on the simulations (every pruned child replaced by the next-ranked one, a stalled
# tier widened, the oracle ranker's own; planner.simulation_bound), the tree size without pruning, an
# estimated time of that at simulations_per_second per worker, and a refusal when the bound is above
# max_simulations unless --force. When stderr is not a terminal the progress line is written every
# progress_interval_s seconds (a terminal gets one line rewritten in place).
cost_guard:
  max_simulations: 300000          # the bound's worst case, about 2 h on 2 workers at 20/s: the README's beam d 60 with --compare random (296,800 at worst) runs; exhaustive d 4 (1.5 million) is refused
  simulations_per_second: 20.0     # per worker: the README demo planned 3,185 simulations in 84.7 s on 2 workers (loaded)
  progress_interval_s: 10.0
