# layervec: raster image -> layered SVG. Every key can be overridden on the command line.
defaults:
  - method: layered
  - simplifier: regions   # the paper's is sds (needs Stable Diffusion); l0 | gaussian | bilateral | slic | none
  - segmenter: flat       # the paper's is sam (needs SAM); felzenszwalb | hierarchical
  - color: dominant
  - evaluation/segmenter: coarse   # the VeC reference masks: coarse | nested | sam
  - _self_
  - preset: null          # a named set of the settings below: compact (the fewest paths for flat artwork), paper (the paper as written, no addition of this project); after _self_, so it wins

input: null            # an image (a raster or an SVG), a folder or a glob (a batch: one run folder each, summary.csv); null = the bundled sample (data/astronaut.png)
num_paths: 128         # N: the total path budget of the SVG
canvas:
  size: 256            # long side in pixels; the other side follows the aspect ratio
  background: [1.0, 1.0, 1.0]   # RGB in [0, 1] under transparent pixels
seed: 0
objective: null        # a figure of metrics.json (mse, select_iou, seconds.total, ...) the run returns (a batch: the mean), for Hydra's sweepers
device: cpu            # cpu | cuda | cuda:N
threads: auto          # torch threads per process: auto = 1 (fastest for this many small operations; see pipeline/threads.py), or N
jobs: auto             # a batch: images vectorized side by side, each in its own process (auto = one per core), or N
dataset: data          # folder of images for the experiments (conf/experiment/), relative to the working directory
cache_dir: ${oc.env:LAYERVEC_CACHE_DIR,null}   # null = <repo>/cache
cache:
  lock: flock          # flock (local disk) | lockfile (O_EXCL lock files, for NFS-like shares)
  stale_seconds: 3600  # a lockfile older than this belongs to a dead run

raster:                     # the differentiable rasterizer's anti-aliasing, as the optimisation stages use it
  filter_radius: 0.6        # px of the canvas on either side of an edge: about a viewer's anti-aliasing of exact edges (null = the rasterizer's FILTER_RADIUS)
  filter_radius_photo: 1.2  # ... on a photo: px from a 512 px canvas up, scaled with the side below (0.6 at 256), never below filter_radius (null = filter_radius)

load:
  _target_: stages.load.LoadImage
  path: ${input}
  size: ${canvas.size}
  background: ${canvas.background}

layer_masks:
  _target_: stages.layer_masks.LayerMasks
  duplicate_iou: 0.7        # IoU above which a mask duplicates one already placed
  swallow_fraction: 0.5     # share of a smaller placed mask that a larger one may not cover
  inside_fraction: 0.5      # share of a mask inside a larger one that sends it a layer forward
  plain_background: 0.1     # RGB distance: masks mostly inside the plain background are not drawn in front (null = off, the paper)
  background_share: 0.8     # ... "mostly": this share of the mask
  same_colour: 0.1          # RGB distance: a mask in front of the mask it lies in, with its colour, is a piece of it and dropped (null = off, the paper)
  min_area: ${segmenter.min_area}   # px at 512: a mask the plain background cut leaves smaller than this is left out
  rim_radius: 6.0           # px at 512: ... and one it took half of and left thinner than this (inscribed radius); on flat artwork a mask this thin of the colour of a shape it touches joins that shape: both a shape's rim (0 = off)
  behind_outline: 2.0       # px at 512: on flat artwork a shape reaches this far behind a part on its outline (a roof on a house), not behind all of it (null = the whole part, the paper)
  join_hidden: true         # on flat artwork, pieces of one colour that a shape in front cuts apart (a face cut by its glasses) become one shape behind it (false = the paper)

init_paths:
  _target_: stages.init_paths.DouglasPeuckerInit
  num_paths: ${num_paths}
  structure_fraction: 0.125 # share of num_paths the structure layers may use (the paper: at most 0.5; the release: 0.4)
  structure_fraction_flat: 0.25   # ... on flat-colour artwork, whose masks are its objects (null = structure_fraction everywhere)
  epsilon: 2.0              # Douglas-Peucker tolerance, px at 512 (the release: 5)
  bridge_width: 3.0         # width of the lines joining a mask's pieces, px at 512
  outline: curves           # curves: fitted cubics, corners kept | polygon: Douglas-Peucker, straight segments (the paper)
  fit_tolerance: 1.0        # curves: largest distance of the outline from the mask's boundary, px at 512 (at most half a canvas px)
  complete_hidden: false    # grow each structure mask, within its convex hull, under the masks in front of it

structure:
  _target_: stages.structure.StructureOptimizer
  iterations: 50
  lr_points: 1.0
  lr_colours: 0.01
  betas: [0.9, 0.9]
  eps: 1.0e-6
  overlap_weight: 2.0e-7    # on the raw pixel sum at 512 x 512 (the paper writes 1e-8)
  overlap_theta: 0.698      # 178/255: darker than one path at overlap_alpha over white
  overlap_alpha: 0.3
  composite_weight: 0.02    # MSE of the full composite against the input
  max_size: 512             # px: a larger canvas is optimised shrunk to this long side (null = at full size); refit fits the edges at full size
  colour_low: 0.2           # random mask colours are uniform in [colour_low, 1]
  seed: ${seed}
  device: ${device}
  filter_radius: ${raster.filter_radius}
  filter_radius_photo: ${raster.filter_radius_photo}

refit:                      # the coloured structure paths fitted to the input's edges (not in the paper)
  _target_: stages.refit.StructureRefit
  iterations: 30            # Adam steps on the structure points alone; 0 = the paper's (no refit)
  lr_points: 0.2            # px at 512
  betas: [0.9, 0.9]
  eps: 1.0e-6
  background: ${canvas.background}
  device: ${device}
  filter_radius: ${raster.filter_radius}
  filter_radius_photo: ${raster.filter_radius_photo}

visual:
  _target_: stages.visual.VisualRefinement
  num_paths: ${num_paths}
  rounds: 5
  add_fraction: 0.6         # rounds 0..3 add this share of the missing paths (or of the error regions, when fewer), the last all of them
  iterations: 100           # fidelity steps per round
  cleanup_iterations: 50    # more steps after each clean-up
  error_threshold: 0.025    # per-pixel squared error below this needs no path
  bins: 137                 # quantile bins of the error
  min_region_area: 1.0      # smallest error region that gets a path: px at 512, scaled with the canvas side (at least 1 px)
  min_region_area_flat: null   # ... on flat-colour artwork (null = min_region_area): 16 leaves no specks along its edges (preset=compact)
  epsilon: ${init_paths.epsilon}
  bridge_width: ${init_paths.bridge_width}
  outline: ${init_paths.outline}
  fit_tolerance: ${init_paths.fit_tolerance}
  insert_cover: 0.7         # a region covering this share of a structure path ...
  insert_area_ratio: 1.1    # ... and larger than this times its area goes behind it
  remove_threshold: 7.0     # render change (sum |diff| at 512 x 512) below which a path is removed
  merge_min_overlap: 3.0    # px at 512 two paths must share to be merged ...
  merge_colour_distance: 0.1   # ... with RGBA fills this close (L1)
  lr_points: 4.0            # Adam's step for the points, px at 512, scaled with the canvas side (the paper: 1.0 at 512)
  lr_points_flat: 2.0       # ... on flat-colour artwork, whose error is along exact edges (null = lr_points everywhere)
  lr_colours: 0.01
  betas: [0.9, 0.9]
  eps: 1.0e-6
  clear_weight: 1.0         # on a transparent input, the weight of what the paths hide of its fully clear pixels: a white path spilling there shows on a coloured page (0 = the paper)
  grow_distance: 32.0       # px at 512: each new path's error region first takes in the error of its connected part within this distance, up to the next new region's: a thin stroke that falls in many error bins starts as one path, not specks (0 = off, the paper)
  contain_weight: 0.0       # > 0: also penalise the share of each visual path outside its segment of the input (not in the paper)
  contain_in: segment       # ... segment: the input's level-0 segments | structure: the structure paths' shapes
  split_at_objects: false   # error regions stop at the structure paths' borders, so a new path starts inside one object
  plain_background: ${layer_masks.plain_background}   # no new path where the image shows its plain background (null = the paper)
  plateau_tolerance: 0.0    # stop a round's steps once the loss of the last plateau_window steps fell less than this share (0 = the paper's fixed schedule)
  plateau_window: 10
  keep_best: true           # the last round's steps end on the scene of lowest loss they passed through, not on their last (false = the paper)
  random_positions: false   # true: the paths for which no error region is left start at random points, so a round always adds them (LIVE's release)
  seed: ${seed}             # ... drawn from this seed
  final_cleanup: plain      # after the last round: plain = the nearly invisible paths mostly on the plain background, and the patches of its colour there | all | none (the paper)
  patch_threshold: 21.0     # ... but a patch whose removal changes the render by more than this (as remove_threshold) stays: it hides a defect that would show (null = every patch goes)
  final_cleanup_tolerance: null  # ... with all: the removals together raise the squared error by at most this share of it (null: no bound)
  skip_after_idle: 0.2      # a middle round keeping less than this share of its new paths skips to the last round (0 = the paper's schedule)
  background: ${canvas.background}
  device: ${device}
  filter_radius: ${raster.filter_radius}
  filter_radius_photo: ${raster.filter_radius_photo}

export:
  _target_: stages.export.ExportSvg
  background: ${canvas.background}
  fill_rule: nonzero
  size: input               # the SVG's width and height: input (the input's own pixels; the canvas is the viewBox) | canvas
  transparent: auto         # leave the background undrawn, as the input's is: auto (where 0.1 % of its pixels or more are clear) | true | false

polish:                     # every path's points and colours fitted once more after the last optimisation (not in the paper)
  _target_: stages.polish.Polish
  iterations: 0             # Adam steps on all paths together; 0 = none (the paper)
  against: viewer           # the error of the SVG as resvg draws it, the gradient from the rasterizer | raster (the rasterizer's own render)
  paths: structure          # whose points move: structure (the structure paths; all where a scene has none, as a baseline's) | all; every colour is fitted
  lr_points: 0.1            # px at 512
  lr_colours: 0.002
  betas: [0.9, 0.9]
  eps: 1.0e-6
  background: ${canvas.background}
  fill_rule: ${export.fill_rule}
  device: ${device}
  filter_radius: ${raster.filter_radius}
  filter_radius_photo: ${raster.filter_radius_photo}

# The same figures for every method (stages/evaluate.py). The VeC masks come from
# evaluation.segmenter (conf/evaluation/segmenter/), a segmentation of the input whatever
# segmenter the method itself uses: coarse (default), nested, or sam (the paper's).
evaluation:
  metrics:
    _target_: stages.evaluate.Evaluate
    vec_masks: 4            # random masks of the input's segmentation per image
    vec_inside: 0.85        # a path counts as inside a mask above this share of its area
    vec_touch: 0.05         # ... and as interacting with it above this share (edge slivers do not count)
    vec_min_share: 0.02     # masks smaller than this share of the canvas are not drawn
    speck_area: 16          # px at 512 (4 at 256): a path drawn on fewer pixels counts as a speck
    seed: ${seed}
    caption: null           # for CLIP similarity (needs local CLIP weights)
    clip_model: openai/clip-vit-base-patch32
    background: ${canvas.background}   # what an SVG with no background layer is drawn over (a transparent one)

# Baselines (conf/method/diffvg.yaml, live.yaml, sglive.yaml, onr.yaml, vtracer.yaml). Every
# differentiable method gets the same budget of optimisation steps as the layered one:
# 50 structure + 5 x 100 visual + 4 x 50 clean-up = 750.
baselines:
  iterations: 750
  lr_points: 2.0            # px at 512: LIVE's and DiffVG's step of 1 px on their 256 px canvases
  random_paths:
    _target_: stages.baselines.RandomPaths
    num_paths: ${num_paths}
    multiplier: 1.0
    segments: 4
    radius: [0.02, 0.1]     # share of the canvas
    seed: ${seed}
  vtracer:
    _target_: stages.baselines.VTracer
    colormode: color
    filter_speckle: 4
    color_precision: 6
    layer_difference: 16
    mode: spline

hydra:
  job:
    name: layervec
  help:
    app_name: layervec
    header: |
      layervec: raster image in, layered SVG out.

        layervec input=IMAGE|FOLDER|GLOB [num_paths=N] [canvas.size=S] [group=option ...] [key=value ...]
        layervec -m num_paths=64,128,256          (a sweep; hydra/launcher=joblib runs jobs side by side)

      A folder or a glob is a batch: one run folder per image and summary.csv.
      objective=METRIC makes a run return that figure, for hydra/sweeper=optuna.
