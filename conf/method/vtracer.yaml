# VTracer: an external, non-differentiable tracer as a reference (its own path count).
name: vtracer
stages:
  load: {config: load}
  visual: {config: baselines.vtracer, inputs: {image: load}}
  export: {config: export, inputs: {scene: visual, image: load}}
  reference_segment: {config: evaluation.segmenter, inputs: {image: load}, report: false}
  evaluate: {config: evaluation.metrics, inputs: {export: export, image: load, segmentation: reference_segment}}
