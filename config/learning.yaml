# Learning to search (paper section IV): training data, per-action SVMs, and the held-out analyses.
# Training and held-out field seeds are disjoint (checked when loaded): every model shipped in models/ is
# trained only on training_seeds, and `snake evaluate` refuses fields a model was trained on.
schema: snake_atomic/learning@1
terrain: rubble
# Rubble field seeds. `snake collect --fields N` uses the first N training seeds (or --seed S: S, S+1, ...).
training_seeds: {start: 1000, count: 200}
held_out_seeds: {start: 9000, count: 100}
collect:
  # mode tiered: the search's tiered greedy search (depth, tier), every expansion recorded (paper IV-C).
  # mode rollout: a cheaper, more diverse design: one path per field of `depth` steps; every node on it
  # is fully expanded (all 35 actions simulated and recorded) and the path follows the best unpruned
  # action, or with probability `epsilon` a random unpruned one.
  mode: tiered
  depth: 6
  tier: 3
  epsilon: 0.3           # rollout mode only
  prune: true            # pruned nodes are recorded (label: no improvement) but never expanded
train:
  # classify: the sign of the reward improvement; regress: the reward change; rank: the order of the actions
  # within each node (a joint pairwise ranking SVM, still 35 weight vectors: each of a node's 5 best actions by
  # the target against each worse one outside them, up to 60 such pairs per node). The shipped ranker
  # (models/default.npz = models/rank_round1.npz, 24 Dec) is a rank model of the tier value on the tier-aware
  # extended features, trained on every row of two data rounds on the physics as configured (issue 31), labelled
  # with the hinge reward: round 0, tiered d 6 / d_tier 2 on rubble fields 1000-1005 (`snake collect --fields 6
  # --depth 6 --tier 2`); round 1, the states the round-0 model's own beam visits on d = 60 paths, every 6th one
  # labelled by a full d_tier 2 expansion, on rubble fields 1006-1008 and rubble_long fields 1009-1011 (`snake
  # collect --mode planner --depth 60 --tier 2 --label-every 6 --model models/rank_configured.npz`), then `snake
  # train --full` on all three folders; chosen on validation beams (docs/results.md "Aggregation round 1"). The
  # round-0 model alone is models/rank_configured.npz; the regressor of the old physics, models/regress_old_physics.npz;
  # a third round on the round-1 beam (not shipped: a tie on validation), models/rank_round2.npz.
  # Table I and the ROC of `snake evaluate` always use the paper's one-step target and 94 features, as the
  # paper defines them.
  kind: rank
  # target one_step: the reward change after the action (the paper's); tier_value: the best reward in the
  # action's subtree within the rest of its tier minus the node's reward (needs tiered data).
  target: tier_value
  # features paper: the 94 of the paper; extended: + joint angles, their magnitudes, the previous action;
  # extended_tier: + whether the scored action is the last of its tier (the search tells the ranker).
  features: extended_tier
  # target_scaling global: the target divided by its spread over all rows; node_z / node_rank: each target
  # standardised / ranked among the actions tried from the same state (a beam compares actions at one node
  # only; the node's shared offset, large where the snake is far across, is taken out).
  target_scaling: node_rank
  samples_per_action: 1000   # the paper's "1000 samples per action"; 0 = the full set
  normalise: true        # per action, zero mean / unit variance
  C: 1.0                # node_rank regressor. On the planner-visited states of fields 1005-1011 (each left out in
                        # turn, 1,656 nodes), every row: C 0.1 / 1.0 gave top-5 shares 0.441 / 0.457 (1000 rows
                        # per action: 0.427 / 0.434); the paper-reward rounds had chosen 0.1 (0.75 vs 0.66 for 0.01)
  # random Fourier features of the features under each action's linear SVM (an approximate RBF-kernel SVM whose
  # map is stored in the model file; snake_planner_node/core/basis.py); 0: the features themselves
  basis_components: 0
  basis_gamma: 0.002     # the kernel's gamma on features standardised over the training rows
  fp_penalty: 1.0        # class weight of the negatives (cost of a false positive)
  fn_penalty: 1.0        # class weight of the positives (cost of a false negative)
  improvement_margin: 0.0   # an action improves when reward_after - node_reward > margin
  max_iter: 20000
  seed: 0                # sampling of the 1000 rows per action
evaluate:
  table_C: 1.0           # C of the Table I classifiers
  # held-out classifier data: rollouts (mode rollout) on the first data_fields held-out seeds
  data_fields: 10
  data_depth: 30
  # ROC: sweep of C and of the false-negative penalty (the false-positive one stays 1)
  roc_C: [0.01, 0.1, 1.0]
  roc_fn_penalty: [0.25, 0.5, 1.0, 2.0, 4.0, 8.0]
  # search comparison on the last search_fields held-out seeds. Unranked tiered d = 6, d_tier = 3 is
  # 2 x (35 + 35^2 + 35^3) = 88,270 simulations per field, 35 times d = 4, d_tier = 2 (2,520): the default
  # comparison is d = 4, d_tier = 2 so that 10 fields fit on 2 cores; --depth/--tier choose others.
  search_fields: 10
  search_depth: 4
  search_tier: 2
  beam: 5
