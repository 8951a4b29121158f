# Segment Anything automatic masks (the paper's segmenter).
# Needs: pip install 'layervec[sam]' and a checkpoint, e.g. sam_vit_h_4b8939.pth.
_target_: stages.sam.SamSegmenter
checkpoint: ${oc.env:LAYERVEC_SAM_CHECKPOINT,null}
model_type: vit_h
points_per_side: 32
pred_iou_thresh: 0.86
stability_score_thresh: 0.85
crop_n_layers: 1
crop_n_points_downscale_factor: 2
min_mask_region_area: 100   # px at 512
box_nms_thresh: 0.7
min_area: 100               # px at 512, after clean-up
device: ${device}
