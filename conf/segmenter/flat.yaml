# Every piece of one flat colour is a mask: for levels painted region by region (simplifier=regions).
_target_: stages.segment.FlatSegmenter
min_area: 100        # masks below this are dropped after clean-up, px at 512
