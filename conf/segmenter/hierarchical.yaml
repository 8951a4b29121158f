# SLIC superpixels merged by mean colour on their adjacency graph; masks at every threshold.
_target_: stages.segment.HierarchicalSegmenter
num_segments: 400
compactness: 10.0
thresholds: [0.06, 0.12, 0.24]   # RGB distances in [0, 1] units, fine to coarse
min_area: 100                    # px at 512
