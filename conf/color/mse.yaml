# Only the fills optimised against the input (shapes fixed).
_target_: stages.color.MseColour
iterations: 100
lr: 0.01
k: 80
seed: ${seed}
svg:                # structure.svg is written as final.svg is
  background: ${canvas.background}
  fill_rule: ${export.fill_rule}
  size: ${export.size}
  transparent: ${export.transparent}
