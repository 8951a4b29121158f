# A region scale-space without weights: a fine partition of the input, then levels that give
# away thin and small regions to their neighbours and merge neighbours of close colour, each
# region painted with its mean colour. Lengths in px at 512, areas in px at 512.
_target_: stages.simplify.RegionSimplifier
scale: 300                       # the fine partition of level 1 (Felzenszwalb)
sigma: 0.8
min_size: 30
radii: [3.0, 6.0, 12.0]          # L2, L3, L4 lose regions thinner than this (inscribed radius) ...
areas: [200, 1000, 4000]         # ... or smaller than this
colour_distance: [0.06, 0.1, 0.16]   # ... then merge neighbours whose mean colours are this close
