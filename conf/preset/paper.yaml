# @package _global_
# The paper's pipeline as it is written, every addition of this project turned off, for
# the comparisons and ablations that measure the paper itself. Its simplifier (SDS) and
# segmenter (SAM) need model weights, so this preset takes the weight-free stand-ins, L0
# smoothing and Felzenszwalb; `preset=paper simplifier=sds segmenter=sam` runs the paper's
# own (command-line choices win). What stays the project's: the SVG's background layer left
# out for a transparent input (as for every method compared) and the rasterizer.
defaults:
  - override /simplifier: l0
  - override /segmenter: felzenszwalb

layer_masks:
  plain_background: null   # no background cut: every mask is layered as it comes
  same_colour: null        # no pieces of a container's colour dropped
  behind_outline: null
  rim_radius: 0
  join_hidden: false
init_paths:
  structure_fraction: 0.5        # at most N/2 structure paths
  structure_fraction_flat: null
  epsilon: 5.0                   # Douglas-Peucker at 5 px (of 512)
  outline: polygon               # straight cubic segments
  complete_hidden: false
color:
  min_visible: 0
  flat_min_visible: null
  mse_iterations_photo: 0
refit:
  iterations: 0                  # the structure is frozen after the colour fit
visual:
  lr_points: 1.0
  lr_points_flat: null
  skip_after_idle: 0             # all five rounds
  keep_best: false
  final_cleanup: none
  clear_weight: 0
  contain_weight: 0
  split_at_objects: false
  min_region_area_flat: null
  grow_distance: 0               # each path starts on its error region alone
  plateau_tolerance: 0
polish:
  iterations: 0
