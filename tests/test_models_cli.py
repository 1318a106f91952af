"""`stairloc models` (make models): the training config it is given reaches the trainer and the
model card. The rendering and the training themselves are benchmarks, not tests."""

from __future__ import annotations

import pytest

from stairloc.cli import build_parser
from stairloc.cli import models as models_cli


class _StoppedError(Exception):
    pass


def test_a_training_config_reaches_the_trainer(tmp_path, monkeypatch):
    pytest.importorskip("torch")
    import stairloc.training.trainer as trainer

    seen = {}

    def train(args):
        seen["args"] = args
        raise _StoppedError

    monkeypatch.setattr(models_cli, "render_synthetic", lambda work, n, seed, held_out=False: [])
    monkeypatch.setattr(models_cli, "write_data_yaml", lambda work, synth, rf: work / "d.yaml")
    monkeypatch.setattr(trainer, "train_resumable", train)
    args = build_parser().parse_args(["models", "--stairs-rf", str(tmp_path), "--work",
                                      str(tmp_path / "w"), "--hyp", "recipe.yaml",
                                      "--epochs", "3"])
    with pytest.raises(_StoppedError):
        args.func(args)
    assert seen["args"].hyp == "recipe.yaml" and seen["args"].epochs == 3
    assert seen["args"].weights == ""                     # from scratch, always


def test_the_model_card_names_the_training_config():
    info = {"img": 320, "epochs": 60, "seed": 0, "hyp": "recipe.yaml", "train_minutes": 109.0,
            "machine": "x86_64, 2 cores", "synthetic_frames": 600, "synthetic_val_frames": 120,
            "metrics": {"map50": 0.5, "map50_95": 0.2, "precision": 0.5, "recall": 0.5,
                        "best_conf": 0.2, "per_class": []},
            "synthetic_val_metrics": None}
    card = models_cli.model_card(info)
    assert "training config recipe.yaml" in card
    del info["hyp"]                                   # a card of a run from before the option
    assert "training config configs/train.yaml" in models_cli.model_card(info)


def test_the_confidence_threshold_is_the_best_f1_confidence_on_the_photos(tmp_path):
    from stairloc.inference.config import load_config

    assert models_cli.choose_conf_threshold({"best_conf": 0.28}) == 0.28
    assert models_cli.choose_conf_threshold({"best_conf": 0.176}) == 0.17    # rounded down
    assert models_cli.choose_conf_threshold({"best_conf": 0.0}) == 0.01      # never zero
    cfg = load_config(models_cli.write_bundle_config(tmp_path / "p.yaml", 0.28))
    assert cfg.detector.conf_threshold == 0.28
    assert cfg.geometry == load_config().geometry               # the rest as packaged


def test_the_model_card_names_the_confidence_threshold():
    info = {"img": 320, "epochs": 60, "seed": 0, "train_minutes": 109.0,
            "machine": "x86_64, 2 cores", "synthetic_frames": 600, "synthetic_val_frames": 120,
            "metrics": {"map50": 0.5, "map50_95": 0.2, "precision": 0.5, "recall": 0.5,
                        "best_conf": 0.2, "per_class": []},
            "synthetic_val_metrics": None, "conf_threshold": 0.2}
    card = " ".join(models_cli.model_card(info).split())
    assert ("Confidence threshold** 0.2 in the bundle's pipeline.yaml (its best-F1 confidence on "
            "the validation photos below)") in card
    del info["conf_threshold"]
    assert "threshold** 0.25 in the bundle's pipeline.yaml (the pipeline default)" in " ".join(
        models_cli.model_card(info).split())
