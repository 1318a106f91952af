"""The ablation's dev split: whole photos on one side, readable by the dataset loader."""

from __future__ import annotations

import shutil
from pathlib import Path

from stairloc.benchmarks.detector_ablation import ROWS, carve_dev_split, photo_key
from stairloc.data.yolo_dataset import load_data_yaml, split_images

from yolo_helpers import make_dataset


def _with_roboflow_copies(root: Path) -> Path:
    """A dataset whose train holds two Roboflow-named copies of each of 8 photos."""
    data = make_dataset(root, n=8)
    images = root / "train" / "images"
    labels = root / "train" / "labels"
    for k in range(8):
        for copy in ("aa11", "bb22"):
            stem = f"photo{k}_jpg.rf.{copy}"
            shutil.copy(images / f"{k}.png", images / f"{stem}.png")
            shutil.copy(labels / f"{k}.txt", labels / f"{stem}.txt")
        (images / f"{k}.png").unlink()
        (labels / f"{k}.txt").unlink()
    return data


def test_dev_split_keeps_copies_together_and_loads(tmp_path: Path) -> None:
    data = _with_roboflow_copies(tmp_path / "ds")
    carved = carve_dev_split(data, tmp_path / "split", fraction=0.25, seed=0)
    spec = load_data_yaml(carved)
    train, dev, test = (split_images(spec, s) for s in ("train", "val", "test"))
    assert len(dev) == 4 and len(train) == 12  # 2 of 8 photos, two copies each
    assert not {photo_key(p) for p in train} & {photo_key(p) for p in dev}
    assert len({photo_key(p) for p in dev}) == 2
    # The dataset's own val (here its train folder) is the never-selected test split.
    assert len(test) == 16


def test_rows_name_only_fields_the_config_has(tmp_path: Path) -> None:
    import yaml

    from stairloc.benchmarks.detector_ablation import merged
    from stairloc.training.train_config import DEFAULT_TRAIN_CONFIG, load_train_config

    base = yaml.safe_load(DEFAULT_TRAIN_CONFIG.read_text())
    for name, (_, hyp, _) in ROWS.items():
        path = tmp_path / f"{name}.yaml"
        path.write_text(yaml.safe_dump(merged(base, hyp)))
        load_train_config(path)  # raises on a field the config does not have
