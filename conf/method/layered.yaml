# The paper's method as a graph of cached stages: name -> config node and inputs.
name: layered
stages:
  load: {config: load}
  simplify: {config: simplifier, inputs: {image: load}}
  segment: {config: segmenter, inputs: {levels: simplify}}
  layer_masks: {config: layer_masks, inputs: {masks: segment, image: load}}
  init_paths: {config: init_paths, inputs: {layers: layer_masks, image: load}}
  structure: {config: structure, inputs: {scene: init_paths, layers: layer_masks, image: load}}
  color: {config: color, inputs: {scene: structure, image: load}}
  refit: {config: refit, inputs: {scene: color, image: load}}
  visual: {config: visual, inputs: {scene: refit, image: load, masks: segment}}
  polish: {config: polish, inputs: {scene: visual, image: load}}
  export: {config: export, inputs: {scene: polish, image: load}}
  reference_segment: {config: evaluation.segmenter, inputs: {image: load}, report: false}
  evaluate: {config: evaluation.metrics, inputs: {export: export, image: load, segmentation: reference_segment}}
