# The robot's own behaviours lose and regain the user: every command ends in a behaviour
# that turns the base (turn back and forth, rotate in a circle), faster than the tracker
# can follow; the report counts the losses and re-acquisitions.
name: moving_robot
description: behaviours that turn the robot lose the user; the tracker must re-acquire
seed: 0
world:
  behaviours: true
tracker:
  rotation_loss: true
users:
  preset: novice
  count: 4
protocol:
  teach: [turn_back_and_forth, rotate_in_circle]
  commands_each: 6
