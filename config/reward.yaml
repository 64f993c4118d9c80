# Reward (paper eq. 1, 2) and the pruning heuristics of section III-C.
schema: snake_atomic/reward@1
c_des: 3.0                 # c_pairwise,des (rad): a fairly straight snake, about 0.17 rad per joint. It only scales R (ranking is unchanged)
pruning:
  backtrack_distance: 0.05 # m: prune when the snake's mean lateral position fell this far below the search root's
  coil_distance: 0.06      # m: prune when two bodies at least coil_min_separation apart along the chain come this close
  coil_min_separation: 3
  # infeasible joints: pitch and yaw of one pair both beyond joints.infeasible_fraction (robot.yaml)
