# O&R (optimize & reduce): 4N random paths optimised, reduced to the N that contribute
# most to the render, optimised again; 2/3 of the step budget before the reduction.
name: onr
oversample:
  _target_: stages.baselines.RandomPaths
  num_paths: ${num_paths}
  multiplier: 4
  segments: 4
  radius: ${baselines.random_paths.radius}
  seed: ${seed}
optimize_all:
  _target_: stages.visual.VisualRefinement
  num_paths: ${num_paths}
  rounds: 1
  iterations: ${share:${baselines.iterations},2,3}
  cleanup: false
  lr_points: ${baselines.lr_points}
  background: ${canvas.background}
  device: ${device}
  filter_radius: ${raster.filter_radius}
  filter_radius_photo: ${raster.filter_radius_photo}
reduce:
  _target_: stages.baselines.ReducePaths
  num_paths: ${num_paths}
  background: ${canvas.background}
optimize_kept:
  _target_: stages.visual.VisualRefinement
  num_paths: ${num_paths}
  rounds: 1
  iterations: ${rest_of_share:${baselines.iterations},2,3}
  cleanup: false
  lr_points: ${baselines.lr_points}
  background: ${canvas.background}
  device: ${device}
  filter_radius: ${raster.filter_radius}
  filter_radius_photo: ${raster.filter_radius_photo}
stages:
  load: {config: load}
  init_paths: {config: method.oversample, inputs: {image: load}}
  optimize: {config: method.optimize_all, inputs: {scene: init_paths, image: load}}
  reduce: {config: method.reduce, inputs: {scene: optimize}}
  visual: {config: method.optimize_kept, inputs: {scene: reduce, image: load}}
  polish: {config: polish, inputs: {scene: visual, image: load}}
  export: {config: export, inputs: {scene: polish, image: load}}
  reference_segment: {config: evaluation.segmenter, inputs: {image: load}, report: false}
  evaluate: {config: evaluation.metrics, inputs: {export: export, image: load, segmentation: reference_segment}}
