"""The shipped YAML files say what the code does: configs/pipeline.yaml, configs/train.yaml and
the default bundle's pipeline.yaml equal the code's defaults (the bundle's but for the
confidence threshold chosen for its detector, which its model card names), the bundle's names
every field, and every scene YAML loads with no unknown key."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
import yaml

from stairloc.inference.config import PipelineConfig, config_mapping, load_config

ROOT = Path(__file__).resolve().parents[1]


def _leaves(mapping: dict, prefix: str = "") -> set[str]:
    out = set()
    for k, v in mapping.items():
        out |= _leaves(v, f"{prefix}{k}.") if isinstance(v, dict) else {f"{prefix}{k}"}
    return out


def test_the_pipeline_yaml_is_the_code_default():
    assert load_config(ROOT / "configs" / "pipeline.yaml") == PipelineConfig()


def test_the_default_bundle_ships_every_field_resolved():
    path = ROOT / "bundles" / "default" / "pipeline.yaml"
    if not path.is_file():
        pytest.skip("this checkout has no default bundle (make models)")
    written = yaml.safe_load(path.read_text())
    assert _leaves(written) == _leaves(config_mapping(PipelineConfig()))
    cfg = load_config(path)
    conf = cfg.detector.conf_threshold
    assert dataclasses.replace(cfg, detector=dataclasses.replace(
        cfg.detector, conf_threshold=PipelineConfig().detector.conf_threshold)) == PipelineConfig()
    card = " ".join((path.parent / "MODEL_CARD.md").read_text().split())
    assert f"**Confidence threshold** {conf:g} in the bundle's pipeline.yaml" in card


def test_a_resolved_config_reads_back_equal(tmp_path):
    from stairloc.inference.config import resolved_config_yaml

    cfg = dataclasses.replace(PipelineConfig(), geometry=dataclasses.replace(
        PipelineConfig().geometry, rise_range_m=(0.1, 0.2), min_nosings=4))
    path = tmp_path / "p.yaml"
    path.write_text(resolved_config_yaml(cfg, "test"))
    assert load_config(path) == cfg


def test_the_train_yaml_is_the_code_default():
    pytest.importorskip("torch")
    from stairloc.training.train_config import DEFAULT_TRAIN_CONFIG, TrainConfig, load_train_config

    assert load_train_config(DEFAULT_TRAIN_CONFIG) == TrainConfig()


@pytest.mark.parametrize("path", sorted((ROOT / "configs" / "synth").glob("*.yaml")),
                         ids=lambda p: p.name)
def test_every_scene_yaml_loads_with_no_unknown_key(path):
    from stairloc.data.synth.scene import load_synth_config

    load_synth_config(path)      # an unknown key is a ConfigError naming it


def test_a_scene_yaml_with_an_unknown_nested_key_is_refused(tmp_path):
    from stairloc.data.synth.scene import load_synth_config
    from stairloc.inference.common.errors import ConfigError

    data = yaml.safe_load((ROOT / "configs" / "synth" / "indoor.yaml").read_text())
    data["intrinsics"]["fxx"] = 380.0
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match=r"intrinsics\.fxx: unknown field"):
        load_synth_config(path)
    data["intrinsics"] = {"fx": 300.0}              # the others keep their defaults
    path.write_text(yaml.safe_dump(data))
    assert load_synth_config(path).camera_intrinsics.fx == 300.0


def test_limits_hold_for_values_set_in_code_too():
    """A config changed with dataclasses.replace is checked by the same declared limits."""
    from stairloc.inference.common.errors import ConfigError

    cfg = PipelineConfig()
    bad = dataclasses.replace(cfg, lines=dataclasses.replace(
        cfg.lines, depth_edges=dataclasses.replace(cfg.lines.depth_edges, min_support=1.5)))
    with pytest.raises(ConfigError, match=r"lines\.depth_edges\.min_support: expected a "
                                          r"fraction in \(0, 1\]"):
        bad.validate()
    assert cfg.validate() is cfg


def test_a_partial_config_over_a_bundle_changes_only_the_fields_it_names(tmp_path):
    """``--config`` with a bundle: the fields the file names replace the bundle's, the rest
    (its detector's own confidence threshold among them) stay the bundle's."""
    from stairloc.inference.bundle import default_bundle
    from stairloc.inference.pipeline import Pipeline

    bundle = default_bundle()
    if bundle is None:
        pytest.skip("this checkout has no default bundle (make models)")
    own = load_config(bundle / "pipeline.yaml")
    path = tmp_path / "mine.yaml"
    path.write_text("geometry:\n  min_nosings: 4\n")
    pipe = Pipeline.open(config=path)
    assert pipe.config.geometry.min_nosings == 4
    assert pipe.config.geometry.max_tilt_deg == own.geometry.max_tilt_deg
    assert pipe.config == dataclasses.replace(own, geometry=dataclasses.replace(
        own.geometry, min_nosings=4))
    assert pipe.detector.conf_threshold == own.detector.conf_threshold
    path.write_text("detector:\n  conf_threshold: 0.4\n")
    pipe = Pipeline.open(config=path)
    assert pipe.detector.conf_threshold == 0.4 and pipe.config.geometry == own.geometry
    # Without a bundle the same file is read over the code's defaults.
    assert load_config(path) == dataclasses.replace(PipelineConfig(), detector=dataclasses.replace(
        PipelineConfig().detector, conf_threshold=0.4))
