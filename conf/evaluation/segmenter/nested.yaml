# Masks pooled from three nested Felzenszwalb partitions of the input (fine to coarse), a
# stand-in for SAM's whole / part / subpart masks that needs no weights.
_target_: stages.segment.FelzenszwalbSegmenter
scale: [4000, 16000, 64000]
sigma: 0.8
min_size: [2000, 8000, 32000]
min_area: 2000
