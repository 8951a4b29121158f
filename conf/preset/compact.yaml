# @package _global_
# The fewest paths for flat artwork (emoji, clipart, logos): the structure paths' edges are
# fitted to the input's until they settle, so that the structure alone draws nearly all of
# it; Stage II places no path on an error region of a pixel or two (on flat artwork only),
# so no specks are left along the edges to mend single pixels; and the nearly invisible
# paths Stage II leaves are dropped at the end, as long as together they cost at most a
# tenth more squared error. On the vector images of data/ at 128 paths: 15 paths an image
# instead of 82, none of them a speck, a third of the default's MSE, less error drawn at 4x
# the canvas, the same one-click selection; VeC and the first quarter of the paths fall,
# because they count paths (README, "Presets"). A photo keeps nearly its whole budget
# either way.
refit:
  iterations: 100
visual:
  min_region_area_flat: 16
  final_cleanup: all
  final_cleanup_tolerance: 0.1
