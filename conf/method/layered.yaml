# The paper's method as a graph of cached stages: name -> config node and inputs.
name: layered
stages:
  load: {config: load}
  simplify: {config: simplifier, inputs: {image: load}}
