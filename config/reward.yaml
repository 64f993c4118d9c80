# Reward (paper eq. 1, 2) and the pruning heuristics of section III-C.
schema: snake_atomic/reward@1
# form hinge: R = y_min * exp(-max(0, c_pairwise - c_des)): a bend up to c_des costs nothing, a tighter one is
# charged as in eq. 2. form paper: R = y_min * exp(-(c_pairwise - c_des)), eq. 2 as printed, where c_des only scales
# R, so a straight snake beats a sidewinding one a little further across and every tier of a search ends in a
# relax (docs/results.md, "The reward's form"). The sidewinding gait bends 6.6-6.9 rad; a coiled snake 12 and more.
form: hinge
c_des: 7.0                 # c_pairwise,des (rad): the bend that costs nothing (hinge), about 0.4 rad per joint
pruning:
  backtrack_distance: 0.05 # m: prune when the snake's mean lateral position fell this far below the search root's
  coil_distance: 0.06      # m: prune when two bodies at least coil_min_separation apart along the chain come this close
  coil_min_separation: 3
  # infeasible joints: pitch and yaw of one pair both beyond joints.infeasible_fraction (robot.yaml)
