# LIVE: paths added in blocks 8, 8, 16, 32, 64, 128 (then 128 again) until N, each at the
# largest connected error regions against the input (a circle at each region's centroid);
# all paths optimised after every block.
# The step budget is shared equally by the blocks (the blocks needed for N, see live_steps).
name: live
optimize:
  _target_: stages.visual.VisualRefinement
  num_paths: ${num_paths}
  schedule: [8, 8, 16, 32, 64, 128]
  iterations: ${live_steps:${baselines.iterations},${num_paths},[8,8,16,32,64,128]}
  cleanup: false
  init_shape: circle        # LIVE starts every path as a circle at its error region
  epsilon: ${visual.epsilon}
  lr_points: ${visual.lr_points}
  lr_colours: ${visual.lr_colours}
  background: ${canvas.background}
  device: ${device}
empty:
  _target_: stages.baselines.RandomPaths
  num_paths: ${num_paths}
  multiplier: 0
stages:
  load: {config: load}
  init_paths: {config: method.empty, inputs: {image: load}}
  visual: {config: method.optimize, inputs: {scene: init_paths, image: load}}
  export: {config: export, inputs: {scene: visual, image: load}}
  reference_segment: {config: evaluation.segmenter, inputs: {image: load}, report: false}
  evaluate: {config: evaluation.metrics, inputs: {export: export, image: load, segmentation: reference_segment}}
