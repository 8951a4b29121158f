# Felzenszwalb-Huttenlocher graph segmentation of every level; areas in px at 512 px.
_target_: stages.segment.FelzenszwalbSegmenter
scale: 1000          # larger = larger regions (an area, scaled with the canvas)
sigma: 0.8           # pre-smoothing, px at 512
min_size: 400        # smallest region the graph cut keeps, px at 512
min_area: 100        # masks below this are dropped after clean-up, px at 512
