# A moving robot: while users act, the robot sways (its heading ±10°, and a drive back and
# forth at up to 0.05 m/s, one cycle per 10 s), and every command ends in a behaviour that
# moves the base, so users are lost and re-acquired; the report counts the losses and
# re-acquisitions. The paper's features: --set recognizer.features=paper --set
# recognizer.rule=paper --set 'recognizer.rule_params={}'. The stationary twin:
#   gesturebot run scenarios/moving_robot.yaml --set world.sway_deg=0 \
#     --set world.sway_speed=0 --set world.behaviours=false
name: moving_robot
description: recognition while the robot turns and drives; the tracker must re-acquire
seed: 0
world:
  behaviours: true
  sway_deg: 10.0
  sway_speed: 0.05
  sway_period: 10.0
tracker:
  rotation_loss: true
users:
  preset: novice
  count: 6
recognizer:               # the configuration the sweep chose (docs/sweep.md)
  features: body_velocity
  rule: calibrated
  rule_params: {factor: 1, ratio: 0.9}
protocol:
  teach: [move_right, move_left, turn_back_and_forth, rotate_in_circle]
  commands_each: 6
