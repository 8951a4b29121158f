"""Every option of every config group composes and its stage instantiates."""
from __future__ import annotations

import pytest
from hydra import compose as hydra_compose
from hydra import initialize_config_dir
from hydra.utils import instantiate
from omegaconf import OmegaConf

from conftest import FAST, REPO, run_pipeline
from layervec.api import compose
from pipeline import UserError

CONF = REPO / "conf"
# Groups whose options are Hydra's own machinery rather than stages.
NOT_STAGES = {"hydra", "experiment"}


def group_options():
    """(group, option) of every config group, nested ones (evaluation/segmenter) included."""
    for option in sorted(CONF.glob("*/**/*.yaml")):
        group = option.parent.relative_to(CONF).as_posix()
        if group.split("/")[0] not in NOT_STAGES:
            yield group, option.stem


def compose_with(*overrides):
    return compose(overrides)


# Options backed by model weights: without the weights they must refuse with a UserError
# (tests/test_models.py instantiates them on tiny models).
NEEDS_WEIGHTS = {("simplifier", "sds"), ("segmenter", "sam"), ("evaluation/segmenter", "sam")}


@pytest.mark.parametrize("group, option", list(group_options()))
def test_option_composes_and_instantiates(group, option, image_file, monkeypatch):
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    # The true-object reference reads the SVG source beside the image.
    image_file.with_suffix(".svg").write_text('<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 8 8">'
                                              '<rect width="4" height="4"/></svg>')
    cfg = compose_with(f"{group}={option}", f"input={image_file}", "canvas.size=32")
    for name, spec in cfg.method.stages.items():
        node = OmegaConf.select(cfg, spec.config)
        assert node is not None and "_target_" in node, f"{group}={option}: stage {name} has no config"
        if (group, option) in NEEDS_WEIGHTS and spec.config == group.replace("/", "."):
            with pytest.raises(Exception) as failure:
                instantiate(node, _convert_="all")
            assert isinstance(failure.value.__cause__ or failure.value, UserError)
            continue
        stage = instantiate(node, _convert_="all")
        assert callable(stage.run)


def test_every_group_is_exercised():
    assert {"simplifier", "method", "evaluation/segmenter"} <= {group for group, _ in group_options()}
    assert len([o for g, o in group_options() if g == "simplifier"]) >= 5


def test_slurm_preset_composes():
    pytest.importorskip("hydra_plugins.hydra_submitit_launcher")
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = hydra_compose(config_name="config", overrides=["hydra/launcher=slurm"], return_hydra_config=True)
    assert cfg.hydra.launcher._target_.endswith("SlurmLauncher")
    assert cfg.hydra.launcher.timeout_min > 0


def test_the_compact_preset_sets_its_keys_and_the_command_line_still_wins():
    # The preset comes after the primary config in the defaults list: there, its values win
    # over config.yaml's, and a key given on the command line wins over both.
    default, compact = compose([]), compose(["preset=compact"])
    assert (compact.refit.iterations, compact.visual.final_cleanup, compact.visual.final_cleanup_tolerance,
            compact.visual.min_region_area_flat) == (100, "all", 0.1, 16)
    assert (default.refit.iterations, default.visual.final_cleanup) != (100, "all")
    assert default.visual.min_region_area_flat is None
    assert compose(["preset=compact", "refit.iterations=60"]).refit.iterations == 60
    assert compact.visual.lr_points == default.visual.lr_points


def test_the_paper_preset_turns_every_addition_off_and_the_command_line_still_wins():
    paper, default = compose(["preset=paper"]), compose([])
    # Each key the preset sets is a key of the config (a misspelt one would add a key no
    # stage reads) and takes its value there.
    written = OmegaConf.load(CONF / "preset" / "paper.yaml")
    leaves = [(f"{group}.{key}", value) for group, node in written.items() if group != "defaults"
              for key, value in node.items()]
    assert all(OmegaConf.select(default, path, default="missing") != "missing" for path, _ in leaves)
    assert all(OmegaConf.select(paper, path) == value for path, value in leaves)
    changed = {path for path, value in leaves if OmegaConf.select(default, path) != value}
    assert {"init_paths.outline", "init_paths.epsilon", "refit.iterations", "visual.clear_weight",
            "layer_masks.plain_background", "visual.final_cleanup", "visual.grow_distance"} <= changed
    assert paper.simplifier._target_.endswith("L0Simplifier") and paper.segmenter._target_.endswith("FelzenszwalbSegmenter")
    chosen = compose(["preset=paper", "simplifier=gaussian", "init_paths.epsilon=3"])
    assert chosen.simplifier._target_.endswith("GaussianSimplifier") and chosen.init_paths.epsilon == 3


def test_the_paper_preset_runs_end_to_end(tmp_path, image_file):
    metrics = run_pipeline(tmp_path / "run", tmp_path / "cache", "preset=paper", f"input={image_file}", *FAST, "num_paths=16")
    assert 1 <= metrics["num_structure_paths"] <= 8 and metrics["num_paths"] <= 16  # at most N/2 structure paths
    assert (tmp_path / "run" / "final.svg").is_file()
