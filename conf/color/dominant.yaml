# Most frequent k-means colour of each path's visible pixels.
_target_: stages.color.DominantColour
k: 80
seed: ${seed}
min_visible: 0.25   # below this visible share a path's colour comes from all its pixels (0 = the paper's rule)
flat_min_visible: 0.1   # ... on flat artwork (null = min_visible): a sheep's black outline is 22 % of its silhouette
mse_iterations_photo: 100   # on a photo, the dominant colours then fitted to the input by MSE (color=mse's fit) for this many steps (0 = off, the paper)
mse_lr: 0.01
plain_background: ${layer_masks.plain_background}   # the background path takes the plain background's colour (null = off)
svg:                # structure.svg is written as final.svg is
  background: ${canvas.background}
  fill_rule: ${export.fill_rule}
  size: ${export.size}
  transparent: ${export.transparent}
