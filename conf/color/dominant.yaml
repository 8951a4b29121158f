# Most frequent k-means colour of each path's visible pixels.
_target_: stages.color.DominantColour
k: 80
seed: ${seed}
min_visible: 0.25   # below this visible share a path's colour comes from all its pixels (0 = the paper's rule)
plain_background: ${layer_masks.plain_background}   # the background path takes the plain background's colour (null = off)
