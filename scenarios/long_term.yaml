# Long-term use: the paper-study users keep using the robot, 100 commands each, to see
# online learning settle (Fig. 4 over five examples) and whether anything drifts.
name: long_term
description: the paper-study users giving 100 commands each
seed: 0
users:
  preset: novice
  count: 10
protocol:
  teach: [move_right, move_left, turn_back_and_forth, rotate_in_circle]
  commands_each: 25       # 4 gestures x 25 = 100 commands per user
  order: shuffled
