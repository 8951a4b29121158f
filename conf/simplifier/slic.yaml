# SLIC superpixels filled with their mean colour.
_target_: stages.simplify.SlicSimplifier
num_segments: [400, 200, 100, 50]
compactness: 10.0
