# The true objects of a vector image: each top-level element of its SVG source, rasterised
# on the canvas (stages/objects.py). With them the evaluation scores VeC over every object
# and one-click object selection (edit_iou, select_iou, select_precision).
_target_: stages.objects.SvgObjects
source: null        # the SVG file; null = the .svg of the same name beside the input image
image: ${input}
