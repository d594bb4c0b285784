# Whole-body gestures from motion capture (the DeepMimic clips of pybullet_data, retargeted,
# cut, mirrored) and composed ones: kicks, punches, a jump, spins, jumping jacks, a side
# step, a march, two front kicks with the same arms (real people's kicks differ in the legs
# alone: docs/real.md)... Each taught once by a novice, commanded four times after the attention
# pose; never-taught arm gestures and everyday motions are the negatives. Judged by the
# behaviour that would run, in a dry run (the robot does not move). docs/users.md.
name: whole_body
description: 16 whole-body gestures taught once each by novices; 4 commands each; negatives
seed: 0
world:
  behaviours: false
  render: false
users:
  preset: novice
  count: 10
protocol:
  teach: [kick, kick_left, punch, punch_left, spinkick, jump, spin, dance, duck, side_step,
          jumping_jacks, two_handed_push, punch_combo, march, front_kick, front_kick_left]
  commands_each: 4
  order: shuffled
  everyday: [wave, clap, push, scratch_head, stretch, check_watch, fold_arms, hands_on_hips]
  everyday_each: 8
  everyday_armed: true
