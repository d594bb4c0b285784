# The paper's user study (§V.A), in simulation: ten novice users; each teaches the four
# gestures once (T-pose, gesture, idle, then picks the behaviour), then gives four
# commands of each (attention pose, gesture, idle), sixteen in all, in a random order.
# The robot runs every recognised behaviour.
name: paper_study
description: Hamlet, Emami & Crane, section V.A, with simulated novices
seed: 0
world:
  render: true          # occlusion: what stands in front of a joint (160 x 120 camera) hides it
  behaviours: true
tracker:
  calibration_delay: 3.0
recognizer:
  band: 10
  max_examples: 5
  rule: paper
users:
  preset: novice
  count: 10
  distance: 3.9
protocol:
  teach: [move_right, move_left, turn_back_and_forth, rotate_in_circle]
  commands_each: 4
  order: shuffled
