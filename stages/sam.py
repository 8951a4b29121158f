"""The paper's segmenter: Segment Anything's automatic mask generator on every level.

Needs the optional extra ``sam`` (``pip install 'layervec[sam]'``) and a checkpoint
(``segmenter.checkpoint``, e.g. ``sam_vit_h_4b8939.pth`` for ``model_type=vit_h``). The
generator settings are the public release's; its masks go through the same clean-up as
the classical segmenters (holes filled, pieces split, tiny ones dropped, sorted by area).
The model is loaded once per run and kept by the stage.
"""
from __future__ import annotations

import importlib
import logging
from pathlib import Path
from typing import Any

import numpy as np

from pipeline import UserError
from stages.images import length_scale
from stages.segment import Segmenter

log = logging.getLogger(__name__)

CHECKPOINTS = {
    "vit_h": "https://dl.fbaipublicfiles.com/segment_anything/sam_vit_h_4b8939.pth",
    "vit_l": "https://dl.fbaipublicfiles.com/segment_anything/sam_vit_l_0b3195.pth",
    "vit_b": "https://dl.fbaipublicfiles.com/segment_anything/sam_vit_b_01ec64.pth",
}
CLASSICAL = "the classical segmenters (segmenter=felzenszwalb|hierarchical) need no weights"
# The same stage segments the levels (segmenter=sam) or gives the VeC reference masks
# (evaluation/segmenter=sam); the environment variable serves both.
WHERE = "segmenter.checkpoint=PATH, evaluation.segmenter.checkpoint=PATH or LAYERVEC_SAM_CHECKPOINT=PATH"


class SamSegmenter(Segmenter):
    VERSION = 1
    LIBRARIES = ("torch", "segment-anything", "numpy", "scipy")

    def __init__(self, checkpoint: str | None = None, model_type: str = "vit_h", points_per_side: int = 32,
                 pred_iou_thresh: float = 0.86, stability_score_thresh: float = 0.85, crop_n_layers: int = 1,
                 crop_n_points_downscale_factor: int = 2, min_mask_region_area: float = 100.0,
                 box_nms_thresh: float = 0.7, min_area: float = 100.0, device: str = "cpu"):
        super().__init__(min_area)
        if model_type not in CHECKPOINTS:
            raise UserError(f"segmenter.model_type must be one of {', '.join(CHECKPOINTS)}, got {model_type!r}")
        try:
            importlib.import_module("segment_anything")
        except ImportError as error:
            raise UserError(f"SAM needs segment-anything ({error.name or 'an import'} is missing): "
                            f"pip install 'layervec[sam]'; {CLASSICAL}") from None
        name = Path(CHECKPOINTS[model_type]).name
        if checkpoint is None:
            raise UserError(f"SAM needs its checkpoint {name} ({WHERE}); download it with "
                            f"`wget {CHECKPOINTS[model_type]}`; {CLASSICAL}")
        self.checkpoint = str(Path(checkpoint).expanduser())
        if not Path(self.checkpoint).is_file():
            raise UserError(f"SAM checkpoint {self.checkpoint!r} does not exist; download {name} with "
                            f"`wget {CHECKPOINTS[model_type]}` and pass {WHERE}; {CLASSICAL}")
        self.model_type, self.device = model_type, device
        self.settings = dict(points_per_side=int(points_per_side), pred_iou_thresh=float(pred_iou_thresh),
                             stability_score_thresh=float(stability_score_thresh), crop_n_layers=int(crop_n_layers),
                             crop_n_points_downscale_factor=int(crop_n_points_downscale_factor),
                             box_nms_thresh=float(box_nms_thresh))
        self.min_mask_region_area = float(min_mask_region_area)
        self._model: Any = None

    def model(self):
        if self._model is None:
            from segment_anything import sam_model_registry

            self._model = sam_model_registry[self.model_type](checkpoint=self.checkpoint).to(self.device).eval()
        return self._model

    def segment(self, image):
        import torch
        from segment_anything import SamAutomaticMaskGenerator

        area = self.min_mask_region_area * length_scale(image) ** 2
        generator = SamAutomaticMaskGenerator(self.model(), min_mask_region_area=int(round(area)), **self.settings)
        with torch.no_grad():
            found = generator.generate((np.clip(image, 0, 1) * 255).round().astype(np.uint8))
        # Every SAM mask is a label image of its own (masks overlap across granularities).
        return [np.where(item["segmentation"], 0, -1) for item in found]
