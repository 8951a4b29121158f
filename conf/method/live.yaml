# LIVE: paths added in blocks 8, 8, 16, 32, 64, 128 (then 128 again) until N, each at the
# largest connected error regions against the input, as LIVE's release does: small circles
# (radius 5 px on the 256 px canvases of the experiments) at each region, 200 quantile bins;
# all paths optimised after every block. As in LIVE's release, errors below 0.1 (squared,
# summed over the channels) need no path, and a path for which no error region is left
# starts at a random point, so that LIVE always has its N paths. LIVE's losses:
# the squared error weighted by its UDF (1 on the boundary of the block's new paths, 0 from
# 10 px on at 256 px, earlier blocks' weights kept) and its Xing (self-crossing) loss.
# The step budget is shared equally by the blocks (the blocks needed for N, see live_steps).
name: live
optimize:
  _target_: stages.visual.VisualRefinement
  num_paths: ${num_paths}
  schedule: [8, 8, 16, 32, 64, 128]
  iterations: ${live_steps:${baselines.iterations},${num_paths},[8,8,16,32,64,128]}
  cleanup: false
  init_shape: circle        # LIVE starts every path as a circle at its error region ...
  init_radius: 10.0         # ... of this radius, px at 512 (null: the region's area)
  error_threshold: 0.1       # LIVE's: squared error summed over the channels
  random_positions: true    # LIVE's fallback: no error region left, a random point
  seed: ${seed}
  bins: 200                 # LIVE's quantile bins
  udf_distance: 20.0        # LIVE's UDF loss: the error counts within this distance of the new paths' boundary (px at 512)
  xing_weight: 3.3e-6       # LIVE's Xing loss: its 0.01 x 1e-3, over 3 for our error averaged over the channels
  epsilon: ${visual.epsilon}
  lr_points: ${baselines.lr_points}
  lr_colours: ${visual.lr_colours}
  background: ${canvas.background}
  device: ${device}
  filter_radius: ${raster.filter_radius}
  filter_radius_photo: ${raster.filter_radius_photo}
empty:
  _target_: stages.baselines.RandomPaths
  num_paths: ${num_paths}
  multiplier: 0
stages:
  load: {config: load}
  init_paths: {config: method.empty, inputs: {image: load}}
  visual: {config: method.optimize, inputs: {scene: init_paths, image: load}}
  polish: {config: polish, inputs: {scene: visual, image: load}}
  export: {config: export, inputs: {scene: polish, image: load}}
  reference_segment: {config: evaluation.segmenter, inputs: {image: load}, report: false}
  evaluate: {config: evaluation.metrics, inputs: {export: export, image: load, segmentation: reference_segment}}
