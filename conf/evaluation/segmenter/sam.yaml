# Segment Anything's automatic masks of the input, the paper's own reference: the method's
# SAM settings (conf/segmenter/sam.yaml; needs its checkpoint), masks of 2000 px at 512 or more.
defaults:
  - /segmenter@_here_: sam
  - _self_
min_area: 2000
