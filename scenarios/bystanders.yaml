# False positives: a second person walks back and forth in view behind the user, and
# the user, besides commanding, makes everyday motions (scratching the head, stretching,
# checking a watch, folding the arms, hands on the hips) after raising the left hand --
# none of them a taught gesture. The report counts false positives per hour of such
# motion.
name: bystanders
description: a bystander walking in view; everyday non-gesture motions
seed: 0
users:
  preset: novice
  count: 4
protocol:
  teach: [move_right, move_left, turn_back_and_forth, rotate_in_circle]
  commands_each: 2
  everyday_each: 12
bystanders:
  count: 1
  distance: 4.3
