# False positives: a second person walks back and forth in view behind the user, and
# the user, besides commanding, makes everyday motions (scratching the head, stretching,
# checking a watch, folding the arms, hands on the hips) at rest -- none of them a taught
# gesture; and the bystander now and then commands the robot with one of the user's own
# gestures. The report counts every behaviour nobody asked for in one column (false
# positives, negatives included), and false positives per hour of everyday motion.
name: bystanders
description: a bystander walking in view who sometimes commands the robot; everyday non-gesture motions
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
  # six times per user the bystander stops, faces the robot, raises the attention pose and
  # performs one of the user's gestures (negatives; --set bystanders.with_user=true: at the
  # same time as one of the user's commands)
  acts: 6
