# layervec: raster image -> layered SVG. Every key can be overridden on the command line.
defaults:
  - method: layered
  - simplifier: l0
  - _self_

input: null            # image path; null = the bundled sample (data/astronaut.png)
num_paths: 128         # N: the total path budget of the SVG
canvas:
  size: 256            # long side in pixels; the other side follows the aspect ratio
  background: [1.0, 1.0, 1.0]   # RGB in [0, 1] under transparent pixels
seed: 0
device: cpu
cache_dir: ${oc.env:LAYERVEC_CACHE_DIR,null}   # null = <repo>/cache
cache:
  lock: flock          # flock (local disk) | lockfile (O_EXCL lock files, for NFS-like shares)
  stale_seconds: 3600  # a lockfile older than this belongs to a dead run

load:
  _target_: stages.load.LoadImage
  path: ${input}
  size: ${canvas.size}
  background: ${canvas.background}
