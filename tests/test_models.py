"""Model-backed stages on tiny random models built here: never a download."""
from __future__ import annotations

import json
import os

import numpy as np
import pytest

from conftest import FAST, compose_config, run_cli
from pipeline import UserError

os.environ.setdefault("HF_HUB_OFFLINE", "1")


# -- SDS -------------------------------------------------------------------------------
def tiny_diffusion_folder(root):
    """Save a tiny random Stable-Diffusion-shaped model (UNet, VAE, CLIP, tokenizer) to ``root``."""
    torch = pytest.importorskip("torch")
    diffusers = pytest.importorskip("diffusers")
    transformers = pytest.importorskip("transformers")
    torch.manual_seed(0)
    unet = diffusers.UNet2DConditionModel(
        sample_size=8, in_channels=4, out_channels=4, layers_per_block=1, block_out_channels=(16, 32),
        down_block_types=("CrossAttnDownBlock2D", "DownBlock2D"), up_block_types=("UpBlock2D", "CrossAttnUpBlock2D"),
        cross_attention_dim=16, attention_head_dim=4, norm_num_groups=8)
    vae = diffusers.AutoencoderKL(
        in_channels=3, out_channels=3, latent_channels=4, block_out_channels=(16, 32), layers_per_block=1,
        down_block_types=("DownEncoderBlock2D",) * 2, up_block_types=("UpDecoderBlock2D",) * 2, norm_num_groups=8)
    text = transformers.CLIPTextModel(transformers.CLIPTextConfig(
        hidden_size=16, intermediate_size=32, num_attention_heads=2, num_hidden_layers=1, vocab_size=64,
        max_position_embeddings=16, projection_dim=16))
    unet.save_pretrained(root / "unet")
    vae.save_pretrained(root / "vae")
    text.save_pretrained(root / "text_encoder")
    diffusers.DDPMScheduler(num_train_timesteps=1000).save_pretrained(root / "scheduler")
    tokenizer_dir = root / "tokenizer"
    tokenizer_dir.mkdir()
    letters = "abcdefghijklmnopqrstuvwxyz"
    vocab = {"<|startoftext|>": 0, "<|endoftext|>": 1}
    for c in letters:
        vocab[c] = len(vocab)
        vocab[c + "</w>"] = len(vocab)
    (tokenizer_dir / "vocab.json").write_text(json.dumps(vocab))
    (tokenizer_dir / "merges.txt").write_text("#version: 0.2\n")
    transformers.CLIPTokenizer(str(tokenizer_dir / "vocab.json"), str(tokenizer_dir / "merges.txt"),
                               model_max_length=16).save_pretrained(tokenizer_dir)
    return root


@pytest.fixture(scope="module")
def tiny_sd(tmp_path_factory):
    return tiny_diffusion_folder(tmp_path_factory.mktemp("tiny-sd"))


def sds(folder, **settings):
    from stages.sds import SdsSimplifier

    return SdsSimplifier(model=str(folder), **{"steps": 6, "save_steps": [2, 4, 5, 6], "resolution": 16, **settings})


def image(size=20, seed=0):
    rng = np.random.default_rng(seed)
    picture = np.zeros((size, size + 4, 3), np.float32)
    picture[:, : size // 2] = (0.8, 0.2, 0.1)
    return np.clip(picture + rng.normal(0, 0.05, picture.shape), 0, 1).astype(np.float32)


def test_sds_levels_shape_range_and_saved_steps(tiny_sd):
    from stages.sds import sds_levels

    stage = sds(tiny_sd)
    picture = image()
    levels = stage.run(image={"image": picture})["levels"]
    assert levels.shape == (5,) + picture.shape and levels.dtype == picture.dtype
    assert levels.min() >= 0 and levels.max() <= 1
    np.testing.assert_array_equal(levels[0], picture)
    square = np.clip(picture[:, :16] * 1.0, 0, 1)[:16]
    _, record = sds_levels(stage.models(), square, steps=6, save_steps=[2, 4, 5, 6], lr=0.1, t_min=50, t_max=949,
                           loss_scale=2000.0, latent_scale=0.18215, prompt="", guidance=0.0, seed=1, autocast=False)
    assert record["saved_steps"] == [2, 4, 5, 6]
    assert record["latent_change"] > 0
    assert all(50 <= t < 949 for t in record["timesteps"])


def test_sds_is_seeded(tiny_sd):
    picture = image()
    first = sds(tiny_sd, seed=3).run(image={"image": picture})["levels"]
    again = sds(tiny_sd, seed=3).run(image={"image": picture})["levels"]
    other = sds(tiny_sd, seed=4).run(image={"image": picture})["levels"]
    np.testing.assert_array_equal(first, again)
    assert not np.array_equal(first, other)


@pytest.mark.parametrize("mute", ["empty_prompt", "zero_guidance", "both"])
def test_sds_uses_only_the_unconditional_prediction(tiny_sd, mute):
    import torch

    from stages.sds import prompt_embedding

    stage = sds(tiny_sd, mute=mute, prompt="a cat", guidance_scale=7.5)
    models = stage.models()
    empty = prompt_embedding(models, "")
    assert not torch.equal(empty, prompt_embedding(models, "a cat"))
    seen = []
    original = models.unet.forward

    def spy(sample, timestep, encoder_hidden_states=None, **kwargs):
        seen.append(encoder_hidden_states.detach().clone())
        return original(sample, timestep, encoder_hidden_states=encoder_hidden_states, **kwargs)

    models.unet.forward = spy
    try:
        stage.run(image={"image": image()})
    finally:
        models.unet.forward = original
    assert len(seen) == 6 and all(torch.equal(s, empty) for s in seen)


def test_missing_sds_weights_exit_2(tmp_path, image_file):
    pytest.importorskip("diffusers")
    result = run_cli(f"input={image_file}", *FAST, "simplifier=sds", "simplifier.model=nobody/no-such-model",
                     f"hydra.run.dir={tmp_path / 'r'}", cache=tmp_path / "cache")
    assert result.returncode == 2
    line = result.stderr.strip()
    assert len(line.splitlines()) == 1 and "nobody/no-such-model" in line and "need no weights" in line
    assert not (tmp_path / "cache" / "objects").exists() or not any((tmp_path / "cache" / "objects").iterdir())


def test_missing_sds_folder_exit_2(tmp_path, image_file):
    pytest.importorskip("diffusers")
    result = run_cli(f"input={image_file}", *FAST, "simplifier=sds", f"simplifier.model={tmp_path / 'none'}",
                     f"hydra.run.dir={tmp_path / 'r'}", cache=tmp_path / "cache")
    assert result.returncode == 2 and "does not exist" in result.stderr


def test_sds_in_the_pipeline(tmp_path, image_file, tiny_sd):
    from conftest import run_pipeline

    metrics = run_pipeline(tmp_path / "run", tmp_path / "cache", f"input={image_file}", *FAST, "simplifier=sds",
                           f"simplifier.model={tiny_sd}", "simplifier.steps=4", "simplifier.save_steps=[1,2,3,4]",
                           "simplifier.resolution=16")
    assert metrics["num_levels"] == 5 and metrics["num_paths"] >= 1


# -- SAM -------------------------------------------------------------------------------
def tiny_sam():
    torch = pytest.importorskip("torch")
    pytest.importorskip("segment_anything")
    from segment_anything.modeling import ImageEncoderViT, MaskDecoder, PromptEncoder, Sam, TwoWayTransformer

    torch.manual_seed(0)
    embed = 16
    model = Sam(
        image_encoder=ImageEncoderViT(img_size=64, patch_size=16, embed_dim=32, depth=1, num_heads=2,
                                      out_chans=embed, window_size=0, global_attn_indexes=()),
        prompt_encoder=PromptEncoder(embed_dim=embed, image_embedding_size=(4, 4), input_image_size=(64, 64),
                                     mask_in_chans=4),
        mask_decoder=MaskDecoder(num_multimask_outputs=3, transformer=TwoWayTransformer(
            depth=1, embedding_dim=embed, mlp_dim=32, num_heads=2), transformer_dim=embed,
            iou_head_depth=1, iou_head_hidden_dim=16),
    )
    return model.eval()


def test_sam_masks_go_through_the_clean_up(tmp_path):
    from stages.sam import SamSegmenter
    from stages.segment import load_masks

    checkpoint = tmp_path / "tiny.pth"
    model = tiny_sam()
    import torch

    torch.save(model.state_dict(), checkpoint)
    segmenter = SamSegmenter(checkpoint=str(checkpoint), model_type="vit_b", points_per_side=4, crop_n_layers=0,
                             pred_iou_thresh=-10.0, stability_score_thresh=-10.0, min_area=700, min_mask_region_area=0)
    segmenter._model = model  # the tiny architecture is not one of SAM's registered ones
    out = segmenter.run(levels={"levels": np.stack([image(40), image(40, seed=1)])})
    masks = load_masks(out)
    assert len(masks) == len(out["mask_level"]) > 0
    areas = [int(m.sum()) for m in masks[out["mask_level"] == out["mask_level"][0]]]
    assert areas == sorted(areas, reverse=True) and min(areas) >= 700 * (40 / 512) ** 2  # min_area is at 512 px
    from scipy import ndimage

    for mask in masks:  # one piece, no holes
        assert ndimage.label(mask, structure=np.ones((3, 3)))[1] == 1
        assert np.array_equal(ndimage.binary_fill_holes(mask), mask)


def test_missing_extras_are_named(monkeypatch):
    import sys

    from stages.sam import SamSegmenter
    from stages.sds import SdsSimplifier

    monkeypatch.setitem(sys.modules, "diffusers", None)  # makes the import fail
    monkeypatch.setitem(sys.modules, "segment_anything", None)
    with pytest.raises(UserError, match=r"layervec\[sds\].*need no weights"):
        SdsSimplifier()
    with pytest.raises(UserError, match=r"layervec\[sam\].*need no weights"):
        SamSegmenter(checkpoint="x.pth")


def test_missing_sam_checkpoint_exit_2(tmp_path, image_file):
    result = run_cli(f"input={image_file}", *FAST, "segmenter=sam", f"segmenter.checkpoint={tmp_path / 'sam.pth'}",
                     f"hydra.run.dir={tmp_path / 'r'}", cache=tmp_path / "cache")
    assert result.returncode == 2
    line = result.stderr.strip()
    assert len(line.splitlines()) == 1 and ("sam.pth" in line or "segment-anything" in line)


def test_model_options_compose(tmp_path):
    cfg = compose_config("simplifier=sds", "segmenter=sam")
    assert cfg.simplifier.steps == 80 and cfg.simplifier.save_steps == [20, 40, 60, 80]
    assert cfg.segmenter.points_per_side == 32 and cfg.segmenter.pred_iou_thresh == 0.86
    from hydra.utils import instantiate

    with pytest.raises(Exception) as failure:
        instantiate(compose_config("segmenter=sam", f"segmenter.checkpoint={tmp_path / 'x.pth'}").segmenter)
    assert isinstance(failure.value.__cause__ or failure.value, UserError)
