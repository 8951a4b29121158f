# Every piece of one flat colour is a mask: for levels painted region by region
# (simplifier=regions) and flat artwork. A level that is not flat (a photo's L0, a blurred
# level) is segmented by Felzenszwalb with the settings below instead. Areas in px at 512.
_target_: stages.segment.FlatSegmenter
min_area: 100        # masks below this are dropped after clean-up, px at 512
min_radius: 2.0      # ... and masks thinner than this (inscribed radius, px at 512): anti-aliased seams along edges
flat_share: 0.5      # a level is flat when its pieces of min_area or more cover this share of it
scale: 1000          # Felzenszwalb for levels that are not flat (as segmenter=felzenszwalb)
sigma: 0.8
min_size: 400
