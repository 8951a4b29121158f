# The default VeC reference: one coarse Felzenszwalb partition of the input, its cells
# standing for objects as the paper's semantic masks do. A shape drawn behind its details
# (a face behind its eyes) lies in no single cell, so this partition is hard on layering.
_target_: stages.segment.FelzenszwalbSegmenter
scale: 4000
sigma: 0.8
min_size: 2000
min_area: 2000
