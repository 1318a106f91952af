"""YOLO datasets: data.yaml resolution (Ultralytics and Roboflow layouts), label checks, the label
cache, VOC and COCO importers."""

from __future__ import annotations

import json
import os
import pickle
import time

import numpy as np
import pytest

from stairloc.data.label_import import import_coco, import_voc
from stairloc.data.yolo_dataset import check_split, label_path, load_data_yaml, split_images
from stairloc.inference.common.cache import cache_dir
from stairloc.inference.common.errors import ConfigError, InputError

from conftest import shared_path
from yolo_helpers import make_dataset


def test_roboflow_layout_resolves_beside_the_yaml(tmp_path):
    make_dataset(tmp_path / "ds", n=3)
    (tmp_path / "ds" / "data.roboflow.yaml").write_text(
        "train: ../train/images\nval: ../train/images\ntest: ../test/images\nnc: 2\n"
        "names: ['red', 'blue']\n")
    spec = load_data_yaml(tmp_path / "ds" / "data.roboflow.yaml")
    assert len(split_images(spec, "train")) == 3
    with pytest.raises(InputError, match=r"test: \.\./test/images does not exist"):
        split_images(spec, "test")  # only when asked for


def test_ultralytics_path_key_and_txt_lists(tmp_path):
    make_dataset(tmp_path / "root" / "d", n=4)
    lst = tmp_path / "root" / "d" / "few.txt"
    lst.write_text("train/images/0.png\ntrain/images/2.png\n")
    yaml_path = tmp_path / "cfg" / "data.yaml"
    yaml_path.parent.mkdir()
    yaml_path.write_text("path: ../root/d\ntrain: [train/images]\nval: few.txt\n"
                         "names: {0: red, 1: blue}\n")
    spec = load_data_yaml(yaml_path)
    assert spec.names == ["red", "blue"] and spec.root == (tmp_path / "root" / "d").resolve()
    assert [p.name for p in split_images(spec, "val")] == ["0.png", "2.png"]
    assert label_path(split_images(spec, "val")[0]).parts[-2:] == ("labels", "0.txt")


@pytest.mark.parametrize("text, message", [
    ("train: a\n", "missing 'names'"),
    ("names: [a]\n", "missing 'train' and 'val'"),
    ("train: a\nnc: 3\nnames: [a, b]\n", "nc is 3 but names lists 2 classes"),
    ("train: a\nnames: {0: a, 2: b}\n", r"expected keys 0..1"),
    ("train: 5\nnames: [a]\n", "train: expected a path"),
    ("train: a\nnc: two\nnames: [a, b]\n", "nc: expected a positive whole number"),
    ("train: a\nnc: 0\n", "nc: expected a positive whole number"),
    ("path: .nan\ntrain: a\nnames: [a]\n", "path: expected the dataset's root folder"),
])
def test_incomplete_data_yaml_names_the_field(tmp_path, text, message):
    (tmp_path / "data.yaml").write_text(text)
    with pytest.raises(ConfigError, match=message):
        load_data_yaml(tmp_path / "data.yaml")


def test_missing_and_empty_splits(tmp_path):
    (tmp_path / "empty" / "images").mkdir(parents=True)
    (tmp_path / "data.yaml").write_text("train: empty/images\nval: nowhere\nnames: [a]\n")
    spec = load_data_yaml(tmp_path / "data.yaml")
    with pytest.raises(InputError, match="train: no images in empty/images"):
        split_images(spec, "train")
    with pytest.raises(InputError, match="val: nowhere does not exist"):
        split_images(spec, "val")
    with pytest.raises(ConfigError, match="no such file"):
        load_data_yaml(tmp_path / "missing.yaml")


def test_bad_labels_and_images_are_skipped_and_counted(tmp_path):
    data = make_dataset(tmp_path / "ds", n=6)
    lab = tmp_path / "ds" / "train" / "labels"
    img = tmp_path / "ds" / "train" / "images"
    (lab / "0.txt").write_text("0 0.5 0.5 0.2 0.2\n5 0.5 0.5 0.2 0.2\n")       # class 5 >= nc
    (lab / "1.txt").write_text("0 0.9 0.5 0.4 0.2\n1 0.5 0.5 0 0.1\n")         # outside, degenerate
    (lab / "2.txt").write_text("1 0.5 0.5 0.2 0.2\n1 0.5 0.5 0.2 0.2\nfoo\n")  # duplicate, text
    (lab / "3.txt").unlink()                                                   # background
    (img / "4.png").write_bytes(b"not a png")                                  # corrupt
    jpg = (img / "5.png").read_bytes()
    (img / "5.png").unlink()
    import cv2
    _, enc = cv2.imencode(".jpg", cv2.imdecode(np.frombuffer(jpg, np.uint8), 1))
    (img / "5.jpg").write_bytes(enc.tobytes()[:-200])                          # truncated JPEG
    (lab / "5.txt").write_text("0 0.5 0.5 0.2 0.2\n")
    items, report = check_split(load_data_yaml(data), "train")
    assert sorted(i.path.name for i in items) == ["0.png", "1.png", "2.png", "3.png"]
    p = report.problems
    assert p["boxes with a class id outside 0..1"] == 1
    assert p["boxes outside the image (coordinates not in [0, 1])"] == 1
    assert p["degenerate boxes (zero or negative width or height)"] == 1
    assert p["duplicate boxes (removed)"] == 1
    assert p["label rows that are not numbers"] == 1
    assert p["images without a label file (used as background)"] == 1
    assert p["corrupt images"] == 1 and p["truncated JPEG images"] == 1
    assert report.boxes == 1 + 0 + 1 + 0
    assert any("4.png" in line for line in report.lines())


def test_label_cache_is_json_in_the_cache_folder_and_follows_changes(tmp_path):
    data = make_dataset(tmp_path / "ds", n=3)
    spec = load_data_yaml(data)
    check_split(spec, "train")
    caches = list((cache_dir() / "labels").glob("*.json"))
    assert len(caches) == 1 and json.loads(caches[0].read_text())["version"] == 1
    assert not list((tmp_path / "ds").rglob("*.cache"))      # nothing written beside the data
    lab = tmp_path / "ds" / "train" / "labels" / "0.txt"
    time.sleep(0.01)
    lab.write_text("1 0.5 0.5 0.1 0.1\n")
    os.utime(lab)
    items2, _ = check_split(spec, "train")
    assert items2[0].boxes.tolist() == [[1, 0.5, 0.5, 0.1, 0.1]]
    assert len(list((cache_dir() / "labels").glob("*.json"))) == 2


class _Boom:
    def __init__(self, path):
        self.path = path

    def __reduce__(self):
        return (os.system, (f"touch {self.path}",))


def test_labels_cache_pickles_beside_the_dataset_are_never_read(tmp_path):
    data = make_dataset(tmp_path / "ds", n=2)
    marker = tmp_path / "ran"
    for where in (tmp_path / "ds" / "train" / "labels.cache", tmp_path / "ds" / "labels.cache"):
        where.write_bytes(pickle.dumps(_Boom(str(marker))))
    items, _ = check_split(load_data_yaml(data), "train")
    assert len(items) == 2 and not marker.exists()


def test_voc_import(tmp_path):
    (tmp_path / "xml").mkdir()
    (tmp_path / "img").mkdir()
    import cv2
    cv2.imwrite(str(tmp_path / "img" / "a.jpg"), np.zeros((100, 200, 3), np.uint8))
    (tmp_path / "xml" / "a.xml").write_text(
        "<annotation><filename>a.jpg</filename><size><width>200</width><height>100</height>"
        "</size><object><name>up</name><bndbox><xmin>11</xmin><ymin>21</ymin><xmax>110</xmax>"
        "<ymax>70</ymax></bndbox></object><object><name>cat</name><bndbox><xmin>1</xmin>"
        "<ymin>1</ymin><xmax>5</xmax><ymax>5</ymax></bndbox></object></annotation>")
    (tmp_path / "xml" / "b.xml").write_text("<annotation><filename>b.jpg</filename>")
    yaml_path, report = import_voc(tmp_path / "xml", tmp_path / "img", tmp_path / "out",
                                   ["down", "up"])
    assert report.problems["objects of classes not in --names (skipped)"] == 1
    assert sum(v for k, v in report.problems.items() if "XML" in k) == 1
    row = (tmp_path / "out" / "train" / "labels" / "a.txt").read_text().split()
    assert row[0] == "1"
    np.testing.assert_allclose([float(v) for v in row[1:]], [0.3, 0.45, 0.5, 0.5], atol=1e-6)
    items, _ = check_split(load_data_yaml(yaml_path), "train")
    assert len(items) == 1 and items[0].size == (200, 100)


def test_coco_import(tmp_path):
    import cv2
    (tmp_path / "img").mkdir()
    cv2.imwrite(str(tmp_path / "img" / "x.png"), np.zeros((50, 100, 3), np.uint8))
    coco = {"images": [{"id": 7, "file_name": "x.png", "width": 100, "height": 50},
                       {"id": 8, "file_name": "gone.png", "width": 10, "height": 10}],
            "categories": [{"id": 3, "name": "stair_up"}, {"id": 1, "name": "stair_down"}],
            "annotations": [{"image_id": 7, "category_id": 3, "bbox": [10, 5, 40, 20]},
                            {"image_id": 7, "category_id": 1, "bbox": [0, 0, 0, 5]},
                            {"image_id": 7, "category_id": 9, "bbox": [0, 0, 5, 5]}]}
    (tmp_path / "instances.json").write_text(json.dumps(coco))
    yaml_path, report = import_coco(tmp_path / "instances.json", tmp_path / "img",
                                    tmp_path / "out")
    spec = load_data_yaml(yaml_path)
    assert spec.names == ["stair_down", "stair_up"]
    assert report.images == 1 and report.boxes == 1
    assert report.problems["images listed but missing"] == 1
    assert report.problems["boxes without area (skipped)"] == 1
    vals = [float(v) for v in (tmp_path / "out" / "train" / "labels" / "x.txt").read_text().split()]
    np.testing.assert_allclose(vals, [1, 0.3, 0.3, 0.4, 0.4], atol=1e-6)


def test_stairs_rf_roboflow_export_loads():
    yaml_path = shared_path("datasets", "stairs-rf", "data.roboflow.yaml")
    spec = load_data_yaml(yaml_path)
    assert spec.names == ["stair_down", "stair_up"]
    train, report = check_split(spec, "train")
    val, _ = check_split(spec, "val")
    assert (len(train), len(val)) == (792, 60)
    assert report.boxes == 792 and not report.problems


def test_an_image_list_stays_inside_its_dataset(tmp_path):
    make_dataset(tmp_path / "ds", n=2)
    outside = tmp_path / "elsewhere.png"
    outside.write_bytes((tmp_path / "ds" / "train" / "images" / "0.png").read_bytes())
    lst = tmp_path / "ds" / "list.txt"
    lst.write_text(f"train/images/0.png\n{outside}\n")
    (tmp_path / "ds" / "data.yaml").write_text("train: list.txt\nnames: [a]\n")
    spec = load_data_yaml(tmp_path / "ds" / "data.yaml")
    with pytest.raises(InputError, match=r"list\.txt: line 2: .*elsewhere\.png lies outside "
                                         r"the dataset root"):
        split_images(spec, "train")
