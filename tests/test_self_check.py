"""The int8 self-check: a bundle's int8 models against its fp32 references on this CPU, the
verdict cached per bundle and CPU, fp32 with a warning (or a refusal) when int8 disagrees."""

from __future__ import annotations

import json
import logging
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stairloc.cli import main
from stairloc.inference import self_check
from stairloc.inference.bundle import (
    DIGEST_FIELD,
    default_bundle,
    int8_parity,
    load_bundle,
    manifest_digest,
    sha256_file,
)
from stairloc.inference.common.errors import ModelFormatError
from stairloc.inference.parity import line_coverage
from stairloc.inference.pipeline import Pipeline
from stairloc.inference.self_check import (
    ModelParity,
    int8_pays,
    verdict_path,
)

from conftest import one_line_error

coord = st.floats(0, 500, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(x0=coord, y0=coord, x1=coord, y1=coord, cut=st.floats(0.05, 0.95))
def test_a_line_split_in_two_is_the_same_line_and_a_shifted_one_is_not(x0, y0, x1, y1, cut):
    seg = np.array([[x0, y0, x1, y1]])
    if np.hypot(x1 - x0, y1 - y0) < 10:
        return
    mid = seg[0, :2] + cut * (seg[0, 2:] - seg[0, :2])
    halves = np.array([[x0, y0, *mid], [*mid, x1, y1]])
    n, k = line_coverage(seg, halves)
    assert n >= 2 and k == n
    normal = np.array([-(y1 - y0), x1 - x0]) / np.hypot(x1 - x0, y1 - y0)
    shifted = seg + np.tile(3.0 * normal, 2)       # 3 px aside: beyond the 2 px tolerance
    assert line_coverage(seg, shifted)[1] == 0
    assert line_coverage(seg, seg + np.tile(1.5 * normal, 2))[1] == n


def test_a_crossing_line_covers_almost_nothing():
    seg = np.array([[0.0, 100.0, 200.0, 100.0]])
    cross = np.array([[100.0, 0.0, 100.0, 200.0]])
    n, k = line_coverage(seg, cross)
    assert n == 51 and k == 0           # every 4 px over 200 px; the crossing point too is
    assert line_coverage(seg, np.zeros((0, 4))) == (51, 0)   # refused: not the same direction


@pytest.fixture
def default():
    root = default_bundle()
    if root is None or not json.loads((root / "manifest.json").read_text()).get("self_check"):
        pytest.fail("the packaged default bundle has no self-check references")
    return root


def test_the_default_bundle_int8_passes_its_self_check_on_this_cpu(default):
    bundle = load_bundle(default, "int8")
    assert bundle.precision == "int8"
    (result,) = int8_parity(bundle)
    assert result.kind == "detector" and result.images == 8 and result.reference >= 5
    assert result.passed and result.recall >= 0.9 and result.agreement >= 0.9
    assert result.ms > 0 and result.fp32_ms > 0            # timed against its fp32 twin
    assert verdict_path((default / "manifest.json").read_bytes()).is_file()
    # Without a precision asked for, int8 runs where it is the faster one on this CPU.
    expected = "int8" if int8_pays([result]) else "fp32"
    assert load_bundle(default).precision == expected


def _parity(kind: str, ms: float, fp32_ms: float | None) -> ModelParity:
    return ModelParity(kind, "int8", 8, 10, 10, 10, 10, 0.9, ms, fp32_ms)


def test_int8_pays_only_when_a_frame_is_a_tenth_faster():
    assert int8_pays([_parity("detector", 10.0, 11.0)]) is True        # 1.1x: just pays
    assert int8_pays([_parity("detector", 10.0, 10.9)]) is False
    # A frame: both models summed; the line model dominates.
    assert int8_pays([_parity("detector", 20.0, 10.0), _parity("lines", 50.0, 90.0)]) is True
    assert int8_pays([_parity("detector", 5.0, 10.0), _parity("lines", 90.0, 90.0)]) is False
    assert int8_pays([_parity("detector", 10.0, None)]) is None       # not timed
    assert int8_pays([]) is None


@pytest.mark.parametrize(("ms", "fp32_ms", "asked", "picked"), [
    (30.0, 20.0, None, "fp32"),      # int8 slower: the default becomes fp32
    (10.0, 20.0, None, "int8"),      # int8 faster: it stays the default
    (30.0, 20.0, "int8", "int8"),    # asked for: int8 whatever its speed
])
def test_the_default_precision_follows_the_speed_on_this_cpu(default, monkeypatch, caplog, ms,
                                                             fp32_ms, asked, picked):
    monkeypatch.setattr(self_check, "check_models",
                        lambda *a, **k: [_parity("detector", ms, fp32_ms)])
    with caplog.at_level(logging.INFO):
        assert load_bundle(default, asked).precision == picked
        assert Pipeline.open(bundle=default, precision=asked).models_record()["precision"] == (
            picked)
    said = [r.getMessage() for r in caplog.records if "not faster than fp32" in r.getMessage()]
    assert bool(said) == (picked == "fp32")
    assert not [r for r in caplog.records if r.levelno >= logging.WARNING]


def test_parity_runs_on_the_default_pool_and_the_timing_on_one_thread_each(default,
                                                                           monkeypatch):
    # The parity pass is most of a first load's time: onnxruntime's default thread pool; the
    # speed comparison runs each model alone on one thread, in sessions of its own.
    opened = []
    real = self_check._runner

    def runner(path, what, threads):
        opened.append((Path(path).name, threads))
        return real(path, what, threads)

    monkeypatch.setattr(self_check, "_runner", runner)
    models = {"detector": default / "detector.int8.onnx"}
    (result,) = self_check.check_models(default, models, "int8",
                                        fp32_twins={"detector": default / "detector.onnx"})
    assert opened == [("detector.int8.onnx", None), ("detector.int8.onnx", 1),
                      ("detector.onnx", 1)]
    assert result.passed and result.ms > 0 and result.fp32_ms > 0
    opened.clear()
    self_check.check_models(default, models, "int8", threads=1,
                            fp32_twins={"detector": default / "detector.onnx"})
    assert opened == [("detector.int8.onnx", 1), ("detector.onnx", 1)]   # no second session


def test_time_in_turn_alternates_and_takes_medians(monkeypatch):
    clock, calls = [0.0], []

    def model(name: str, ms: list[float]):
        def run(x):
            calls.append(name)
            clock[0] += ms.pop(0) / 1e3
        return run

    monkeypatch.setattr(self_check.time, "perf_counter", lambda: clock[0])
    a = model("int8", [99.0, 3.0, 1.0, 2.0])      # the first (warm-up) run is not counted
    b = model("fp32", [99.0, 7.0, 5.0, 30.0])
    assert self_check.time_in_turn(a, b, np.zeros(1), rounds=3) == pytest.approx((2.0, 7.0))
    assert calls == ["int8", "fp32"] * 4


def _reseal(root):
    """Rewrite the manifest's checksums after a test changed a file on purpose."""
    m = json.loads((root / "manifest.json").read_text())
    for name in m["files"]:
        m["files"][name] = {"sha256": sha256_file(root / name),
                            "bytes": (root / name).stat().st_size}
    m.pop(DIGEST_FIELD)
    m[DIGEST_FIELD] = manifest_digest(m)
    (root / "manifest.json").write_text(json.dumps(m))


@pytest.fixture(scope="module")
def disagreeing(tmp_path_factory):
    """The default bundle with its int8 detector quantised on black images: its activation
    ranges are wrong and it saturates, as int8 kernels can on a CPU without VNNI."""
    pytest.importorskip("onnx")
    from stairloc.export.precision import quantize_int8

    root = tmp_path_factory.mktemp("disagreeing") / "b"
    shutil.copytree(default_bundle(), root)
    black = [np.zeros((1, 3, 320, 320), np.float32)]
    fp32 = (root / "detector.onnx").read_bytes()
    (root / "detector.int8.onnx").write_bytes(quantize_int8(fp32, "images", black, 3))
    _reseal(root)
    return root


def test_a_disagreeing_int8_falls_back_to_fp32_with_one_warning(disagreeing, caplog):
    with caplog.at_level(logging.WARNING):
        bundle = load_bundle(disagreeing)
    assert bundle.precision == "fp32" and bundle.detector.name == "detector.onnx"
    warnings = [r.getMessage() for r in caplog.records if r.levelno >= logging.WARNING]
    assert len(warnings) == 1 and "int8 disagrees with fp32 on this CPU" in warnings[0]
    reproduced = re.search(r"(\d+)% of fp32's boxes reproduced", warnings[0])
    assert reproduced and int(reproduced.group(1)) < 90       # below the bundle's 90 %
    with pytest.raises(ModelFormatError, match="int8 models disagree with fp32 on this CPU"):
        load_bundle(disagreeing, "int8")
    assert load_bundle(disagreeing, "fp32").precision == "fp32"
    pipe = Pipeline.open(bundle=disagreeing)
    assert pipe.models_record()["precision"] == "fp32"


def test_bundle_check_prints_parity_and_speed_and_fails_on_disagreement(disagreeing, default,
                                                                        tmp_path, capsys):
    """(``default`` makes sure the packaged bundle exists for the second call.)"""
    out = tmp_path / "check.json"
    assert main(["bundle", "check", "--bundle", str(disagreeing), "--repeat", "2",
                 "--json", str(out)]) == 1
    text = capsys.readouterr().out
    assert "FAIL" in text and "int8 fails on this CPU" in text and "AVX2" in text
    record = json.loads(out.read_text())
    assert [(r["precision"], r["passed"]) for r in record["rows"]] == [("fp32", True),
                                                                       ("int8", False)]
    assert record["rows"][0]["recall"] == 1.0 and record["rows"][0]["ms"] > 0
    assert main(["bundle", "check", "--bundle", "default", "--repeat", "1"]) == 0
    text = capsys.readouterr().out
    assert "int8 passes on this CPU" in text
    assert "speed at one thread, in turn on one input: int8 " in text
    assert ("int8 is the default here" in text) != ("fp32 is the default here" in text)
    assert main(["bundle", "check", "--bundle", str(tmp_path / "none")]) == 2
    assert "no such folder" in one_line_error(capsys)
    assert main(["bundle", "check", "--repeat", "0"]) == 2
    assert "--repeat 0" in one_line_error(capsys)


def test_the_verdict_is_cached_per_bundle_and_cpu(default, monkeypatch):
    first = int8_parity(load_bundle(default, check_int8=False))

    def must_not_run(*a, **k):
        raise AssertionError("measured again although the verdict is cached")

    monkeypatch.setattr(self_check, "check_models", must_not_run)
    assert int8_parity(load_bundle(default, check_int8=False)) == first
    monkeypatch.setattr(self_check, "cpu_signature", lambda: "another CPU | x86_64 | AVX2,FMA")
    with pytest.raises(AssertionError, match="measured again"):
        int8_parity(load_bundle(default, check_int8=False))


def test_an_unwritable_cache_only_costs_the_check(default, tmp_path, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    monkeypatch.setenv("STAIRLOC_CACHE_DIR", str(blocker / "below-a-file"))
    assert load_bundle(default, "int8").precision == "int8"


def test_a_manifest_of_a_newer_version_is_refused(default, tmp_path):
    root = tmp_path / "b"
    shutil.copytree(default, root)
    m = json.loads((root / "manifest.json").read_text())
    m["version"] = 3
    (root / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(ModelFormatError, match="version 3: this stairloc reads versions 1, 2"):
        load_bundle(root)


def test_quantising_logs_no_preprocessing_advice(caplog):
    pytest.importorskip("onnx")
    from stairloc.export.precision import quantize_int8

    fp32 = (default_bundle() / "detector.onnx").read_bytes()
    with caplog.at_level(logging.INFO):
        logging.getLogger("other").warning("kept")
        quantize_int8(fp32, "images", [np.full((1, 3, 320, 320), 0.5, np.float32)], 3)
    messages = [r.getMessage() for r in caplog.records]
    assert "kept" in messages
    assert not [m for m in messages if "pre-processing" in m]
