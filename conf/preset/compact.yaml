# @package _global_
# The fewest paths for flat artwork (emoji, clipart, logos): the structure paths' edges are
# fitted to the input's until they settle, so that the structure alone draws nearly all of
# it, and the nearly invisible paths Stage II leaves are dropped at the end, as long as
# together they cost at most a tenth more squared error. On the vector images of data/ at
# 128 paths: 24 paths an image instead of 82, a quarter of the default's MSE (half, drawn
# by resvg), the same one-click selection; VeC and the first quarter of the paths fall,
# because they count paths (README, "Presets"). A photo keeps nearly its whole budget
# either way.
refit:
  iterations: 100
visual:
  final_cleanup: all
  final_cleanup_tolerance: 0.1
