# The 35 atomic actions, as data (paper section II). Ids 0..34 are stable: never renumber, only append.
#
# Sign conventions (checked by tests/test_physics.py on the real simulator):
#   joint_<i>_pitch > 0 bends the snake concave-up at joint i (both neighbours rise relative to the joint):
#   a positive joint_1_pitch lifts the head, a positive joint_9_pitch lifts the tail, a negative one arches.
#   joint_<i>_yaw > 0 bends it concave toward -y (the bend opens toward -y, the joint bulges toward +y):
#   a negative joint_1_yaw turns the head toward +y.
#
# Expansion kinds (snake_sim_node/core/expansion.py interprets them; every target is clamped to the joint
# limits and projected out of the infeasible pitch-and-yaw-both-near-limit set):
#   delta: joint-angle changes from the current angles, eased in over the action (smoothstep).
#          pitch / yaw map joint index (1..9) to radians; unnamed joints keep their angle.
#   shift: follow-the-leader: the angle pattern of the named axes moves one joint along the body
#          (toward: tail or head); the joint at the feeding end keeps its angle (feed: keep) or goes
#          to 0 (feed: zero).
#   relax: every named joint moves absolutely toward 0, each control tick by `rate` times its current
#          deviation, so angles shrink geometrically.
#   gait:  a segment of the gait equation angle = A sin(wS n - wT t + delta) (gaits: below), from phase
#          start to end (fractions of one period); the first `blend` of the action eases out of the
#          current angles. Four quarter-period actions in a row are one gait cycle.
schema: snake_atomic/atomic_actions@1
defaults:
  duration: 0.5        # s; every action is this long unless it says otherwise
gaits:
  sidewind:
    # CMU's published sidewinding parameters (A 0.6 / 0.6, wS 0.5, delta pi/4), slowed to a 2 s period
    # (wT = pi instead of 5) so that one quarter period is one 0.5 s action.
    pitch: {amplitude: 0.6, offset: 0.0}
    yaw: {amplitude: 0.6, offset: 0.0}
    spatial_frequency: 0.5
    temporal_frequency: 3.141592653589793
    phase_offset: 0.7853981633974483   # yaw wave leads the pitch wave by delta
    blend: 0.5
actions:
  - {id: 0, name: relax, category: relax, description: "All joints move absolutely toward 0 at a rate proportional to their deviation.",
     relax: {axes: [pitch, yaw], rate: 0.1}}
  - {id: 1, name: head_lift, category: head, description: "Lift the head body off the ground.",
     delta: {pitch: {1: 0.5, 2: 0.3}}}
  - {id: 2, name: head_lower, category: head, description: "Lower the head body toward the ground.",
     delta: {pitch: {1: -0.5, 2: -0.3}}}
  - {id: 3, name: head_turn_left, category: head, description: "Turn the head toward +y.",
     delta: {yaw: {1: -0.5}}}
  - {id: 4, name: head_turn_right, category: head, description: "Turn the head toward -y.",
     delta: {yaw: {1: 0.5}}}
  - {id: 5, name: follow_pitch, category: follow_the_leader, description: "Pass the pitch shape one joint toward the tail (follow-the-leader lift).",
     shift: {axes: [pitch], toward: tail, feed: keep}}
  - {id: 6, name: follow_yaw, category: follow_the_leader, description: "Pass the yaw shape one joint toward the tail.",
     shift: {axes: [yaw], toward: tail, feed: keep}}
  - {id: 7, name: follow_both, category: follow_the_leader, description: "Pass the whole pitch and yaw shape one joint toward the tail.",
     shift: {axes: [pitch, yaw], toward: tail, feed: keep}}
  - {id: 8, name: follow_pitch_clear, category: follow_the_leader, description: "Pass the pitch shape toward the tail and put the head back down.",
     shift: {axes: [pitch], toward: tail, feed: zero}}
  - {id: 9, name: lead_pitch, category: follow_the_leader, description: "Pass the pitch shape one joint toward the head.",
     shift: {axes: [pitch], toward: head, feed: keep}}
  - {id: 10, name: tail_lift, category: tail, description: "Lift the tail body off the ground.",
     delta: {pitch: {9: 0.5, 8: 0.3}}}
  - {id: 11, name: tail_lower, category: tail, description: "Lower the tail body toward the ground.",
     delta: {pitch: {9: -0.5, 8: -0.3}}}
  - {id: 12, name: tail_swing_left, category: tail, description: "Swing the tail toward +y.",
     delta: {yaw: {8: -0.3, 9: -0.5}}}
  - {id: 13, name: tail_swing_right, category: tail, description: "Swing the tail toward -y.",
     delta: {yaw: {8: 0.3, 9: 0.5}}}
  - {id: 14, name: tail_up_and_over, category: tail, description: "Lift the tail and swing it forward over an obstacle (+y).",
     delta: {pitch: {8: 0.3, 9: 0.6}, yaw: {8: -0.3, 9: -0.4}}}
  - {id: 15, name: sidewind_left_0, category: sidewinding, description: "Sidewinding toward +y, first quarter period (push).",
     gait: {name: sidewind, direction: -1, start: 0.0, end: 0.25}}
  - {id: 16, name: sidewind_left_1, category: sidewinding, description: "Sidewinding toward +y, second quarter period (shift contacts).",
     gait: {name: sidewind, direction: -1, start: 0.25, end: 0.5}}
  - {id: 17, name: sidewind_left_2, category: sidewinding, description: "Sidewinding toward +y, third quarter period (push).",
     gait: {name: sidewind, direction: -1, start: 0.5, end: 0.75}}
  - {id: 18, name: sidewind_left_3, category: sidewinding, description: "Sidewinding toward +y, last quarter period (shift contacts).",
     gait: {name: sidewind, direction: -1, start: 0.75, end: 1.0}}
  - {id: 19, name: sidewind_right_0, category: sidewinding, description: "Sidewinding toward -y, first quarter period (push).",
     gait: {name: sidewind, direction: 1, start: 0.0, end: 0.25}}
  - {id: 20, name: sidewind_right_1, category: sidewinding, description: "Sidewinding toward -y, second quarter period (shift contacts).",
     gait: {name: sidewind, direction: 1, start: 0.25, end: 0.5}}
  - {id: 21, name: sidewind_right_2, category: sidewinding, description: "Sidewinding toward -y, third quarter period (push).",
     gait: {name: sidewind, direction: 1, start: 0.5, end: 0.75}}
  - {id: 22, name: sidewind_right_3, category: sidewinding, description: "Sidewinding toward -y, last quarter period (shift contacts).",
     gait: {name: sidewind, direction: 1, start: 0.75, end: 1.0}}
  - {id: 23, name: arch_center, category: body, description: "Push the body together so that its centre segments rise.",
     delta: {pitch: {3: 0.3, 5: -0.6, 7: 0.3}}}
  - {id: 24, name: flatten_center, category: body, description: "Let the centre segments down again.",
     delta: {pitch: {3: -0.3, 5: 0.6, 7: -0.3}}}
  - {id: 25, name: front_lift, category: body, description: "Raise the front third of the body.",
     delta: {pitch: {1: 0.2, 2: 0.2, 3: 0.3}}}
  - {id: 26, name: rear_lift, category: body, description: "Raise the rear third of the body.",
     delta: {pitch: {7: 0.3, 8: 0.2, 9: 0.2}}}
  - {id: 27, name: bend_left, category: body, description: "Bend the whole body into a C opening toward +y.",
     delta: {yaw: {1: -0.12, 2: -0.12, 3: -0.12, 4: -0.12, 5: -0.12, 6: -0.12, 7: -0.12, 8: -0.12, 9: -0.12}}}
  - {id: 28, name: bend_right, category: body, description: "Bend the whole body into a C opening toward -y.",
     delta: {yaw: {1: 0.12, 2: 0.12, 3: 0.12, 4: 0.12, 5: 0.12, 6: 0.12, 7: 0.12, 8: 0.12, 9: 0.12}}}
  - {id: 29, name: s_bend, category: body, description: "Bend the body into an S.",
     delta: {yaw: {1: 0.2, 2: 0.2, 3: 0.2, 4: 0.0, 5: -0.2, 6: -0.2, 7: -0.2, 8: 0.0, 9: 0.2}}}
  - {id: 30, name: s_bend_reverse, category: body, description: "Bend the body into the mirrored S.",
     delta: {yaw: {1: -0.2, 2: -0.2, 3: -0.2, 4: 0.0, 5: 0.2, 6: 0.2, 7: 0.2, 8: 0.0, 9: -0.2}}}
  - {id: 31, name: middle_push_left, category: body, description: "Swing the middle of the body toward +y.",
     delta: {yaw: {3: -0.2, 5: 0.4, 7: -0.2}}}
  - {id: 32, name: middle_push_right, category: body, description: "Swing the middle of the body toward -y.",
     delta: {yaw: {3: 0.2, 5: -0.4, 7: 0.2}}}
  - {id: 33, name: straighten_yaw, category: relax, description: "Yaw joints only move toward 0 (straighten in the plane, keep lifts).",
     relax: {axes: [yaw], rate: 0.1}}
  - {id: 34, name: straighten_pitch, category: relax, description: "Pitch joints only move toward 0 (lay the body down, keep bends).",
     relax: {axes: [pitch], rate: 0.1}}
