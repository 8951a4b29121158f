# DiffVG: N random paths optimised together on the MSE (no layers, no clean-up).
name: diffvg
optimize:
  _target_: stages.visual.VisualRefinement
  num_paths: ${num_paths}
  rounds: 1
  iterations: ${baselines.iterations}
  cleanup: false
  lr_points: ${baselines.lr_points}
  lr_colours: ${visual.lr_colours}
  background: ${canvas.background}
  device: ${device}
  filter_radius: ${raster.filter_radius}
  filter_radius_photo: ${raster.filter_radius_photo}
stages:
  load: {config: load}
  init_paths: {config: baselines.random_paths, inputs: {image: load}}
  visual: {config: method.optimize, inputs: {scene: init_paths, image: load}}
  polish: {config: polish, inputs: {scene: visual, image: load}}
  export: {config: export, inputs: {scene: polish, image: load}}
  reference_segment: {config: evaluation.segmenter, inputs: {image: load}, report: false}
  evaluate: {config: evaluation.metrics, inputs: {export: export, image: load, segmentation: reference_segment}}
