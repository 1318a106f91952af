"""``stairloc bench latency --reference``: the torch eager reference pipeline timed in the same
run as the exported one, and the speed-ups computed from that run."""

from __future__ import annotations

import json

import pytest

pytest.importorskip("torch")

from stairloc.cli import main

from conftest import one_line_error, shared_path


def test_reference_rows_and_speedups_come_from_the_same_run(tmp_path, capsys):
    weights = shared_path("weights", "mlsd_tiny_512_fp32.pth")
    out = tmp_path / "lat.json"
    assert main(["bench", "latency", "--frames", "2", "--threads", "1", "--precision", "fp32",
                 "--reference", str(weights), "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "speed-up" in text and "mlsd-torch-fp32" in text
    record = json.loads(out.read_text())
    ref = [r for r in record["runs"] if r["precision"] == "reference"]
    assert [r["mode"] for r in ref] == ["sequential", "stream"]
    assert all(r["lines"] == "mlsd-torch-fp32" and r["detector"] for r in ref)
    assert ref[0]["ms"]["lines"] > 0 and ref[0]["ms"]["detector"] > 0
    base = ref[0]["fps"]
    rows = {(r["precision"], r["mode"]): r for r in record["speedup_vs_reference"]}
    assert rows[("reference", "sequential")]["speedup"] == pytest.approx(1.0)
    fp32 = next(r for r in record["runs"] if r["precision"] == "fp32" and r["mode"] == "stream")
    assert rows[("fp32", "stream")]["speedup"] == pytest.approx(fp32["fps"] / base)


def test_reference_arguments_are_checked(tmp_path, capsys):
    assert main(["bench", "latency", "--reference-detector", "x.pt"]) == 2
    assert "needs --reference" in one_line_error(capsys)
    assert main(["bench", "latency", "--reference", str(tmp_path / "none.pth")]) == 2
    assert "no such file" in one_line_error(capsys)
