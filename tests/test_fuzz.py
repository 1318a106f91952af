"""The fuzzing harness (benchmarks/fuzz.py) on a few hundred generated cases (the full run is
``stairloc bench fuzz --cases 10000``), its oracle, and each defect it found as a regression."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from stairloc.benchmarks.fuzz import GOOD, Case, fuzz, judge, make_base
from stairloc.cli import main

from conftest import one_line_error


def test_a_few_hundred_generated_cases_are_all_correct_or_clean_errors():
    record = fuzz(main, 240, seed=12345, progress=False)
    bad = {k: v for k, v in record["outcomes"].items() if k not in GOOD and v}
    assert not bad, (bad, record["failures"][:5])
    assert record["outcomes"]["correct"] > 30 and record["outcomes"]["clean_error"] > 100
    assert len(record["by_kind"]) >= 12                 # every entry point was drawn


def test_the_oracle_tells_each_outcome():
    out = Path("/nonexistent/o.json")
    case = Case("x", ["localize", "--json", str(out)], "invalid", ("--roi",))
    assert judge(case, 2, "stairloc: error: --roi: bad\n", False, False) == "clean_error"
    assert judge(case, 0, "", False, False) == "wrong_accept"
    assert judge(case, 2, "stairloc: error: invalid input\n", False, False) == "traceback"
    assert judge(case, 2, "usage: ...\nstairloc: error: --roi\n", False, False) == "traceback"
    assert judge(case, 1, "", True, False) == "traceback"
    assert judge(case, None, "", False, True) == "hang"
    valid = Case("x", ["localize", "--json", str(out)], "valid", ("--roi",))
    assert judge(valid, 2, "stairloc: error: --roi: bad\n", False, False) == "wrong_refuse"
    assert judge(valid, 0, "", False, False) == "half_written"      # no output written


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    return make_base(tmp_path_factory.mktemp("fuzzbase"))


def _localize(base, *extra):
    return ["localize", "--rgb", str(base.folder / "rgb.png"), "--depth",
            str(base.folder / "depth.png"), "--intrinsics", str(base.folder / "cam.yaml"), *extra]


@pytest.mark.parametrize("extra,names", [
    (["--threads=abc"], "--threads"),                   # argparse: one line, not the usage
    (["--camera-height=0"], "--camera-height"),
    (["--camera-height=nan"], "--camera-height"),
    (["--gravity="], "--gravity"),                      # empty: was ignored
    (["--imu="], "--imu"),
    (["--gravity=0,0,0"], "--gravity"),
    (["--imu=0,0,0,2"], "--imu"),
])
def test_flags_found_by_the_fuzzer_are_one_line_naming_the_flag(base, capsys, extra, names):
    line = one_line_error(capsys, main(_localize(base, *extra)))
    assert names in line


@pytest.mark.parametrize("text,field", [
    ("matrix: 5\n", "matrix"),
    ("matrix: {data: 5}\n", "matrix"),
    ("matrix: [[1, 0, 0, 0], [0, 0, 1], [0, -1, 0, 0.7], [0, 0, 0, 1]]\n", "4 rows of 4"),
    ("matrix: [[1, 0, 0, 0], [0, 0, 1, 0], [0, -1, 0, 0.7], [1, 2, 3, 4]]\n", "bottom row"),
])
def test_extrinsics_found_by_the_fuzzer(base, tmp_path, capsys, text, field):
    path = tmp_path / "ext.yaml"
    path.write_text(text)
    line = one_line_error(capsys, main(_localize(base, "--extrinsics", str(path))))
    assert field in line and "ext.yaml" in line


def test_ros_style_extrinsics_matrix_is_read(base, tmp_path, capsys):
    path = tmp_path / "ext.yaml"
    path.write_text("matrix: {rows: 4, cols: 4, data: [1, 0, 0, 0, 0, 0, 1, 0, 0, -1, 0, 0.7, "
                    "0, 0, 0, 1]}\n")
    out = tmp_path / "o.json"
    assert main(_localize(base, "--extrinsics", str(path), "--json", str(out))) == 0
    assert json.loads(out.read_text())["gravity_source"] == "extrinsics"


def test_sizes_that_differ_name_both_files(base, tmp_path, capsys):
    import cv2

    small = tmp_path / "small.png"
    cv2.imwrite(str(small), cv2.imread(str(base.folder / "depth.png"), -1)[:100])
    line = one_line_error(capsys, main(["localize", "--rgb", str(base.folder / "rgb.png"),
                                        "--depth", str(small), "--intrinsics",
                                        str(base.folder / "cam.yaml")]))
    assert "--depth" in line and "small.png" in line and "--rgb" in line


def test_an_infinite_integer_in_a_config_is_a_clean_error(base, tmp_path, capsys):
    cfg = tmp_path / "p.yaml"
    cfg.write_text("parallel:\n  iterations: .inf\n")
    line = one_line_error(capsys, main(_localize(base, "--config", str(cfg))))
    assert "parallel.iterations" in line


def test_bench_fuzz_command_prints_the_table_and_writes_json(tmp_path, capsys):
    out = tmp_path / "fuzz.json"
    assert main(["bench", "fuzz", "--cases", "15", "--seed", "3", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "| all | 15 |" in text and "0 not correct or a clean error" in text
    assert json.loads(out.read_text())["cases"] == 15


def test_a_yaml_boolean_is_no_pixel_coordinate(base, tmp_path, capsys):
    cam = tmp_path / "cam.yaml"
    cam.write_text((base.folder / "cam.yaml").read_text().replace("cy: 240.0", "cy: true"))
    assert "cy: true" in cam.read_text()
    line = one_line_error(capsys, main(["localize", "--rgb", str(base.folder / "rgb.png"),
                                        "--depth", str(base.folder / "depth.png"),
                                        "--intrinsics", str(cam)]))
    assert "cam.yaml: field cy: expected a number, got True" in line


def _write(path: Path, data: bytes) -> str:
    path.write_bytes(data)
    return str(path)


@pytest.mark.parametrize("make,names", [
    (lambda b, t: ["--depth", _write(t / "d.npy", b"")], ("d.npy",)),
    (lambda b, t: ["--json", str(t)], ("--json",)),
    (lambda b, t: ["--json", str(Path(_write(t / "f", b"x")) / "o.json")], ("--json",)),
    (lambda b, t: ["--vis", str(t)], ("--vis",)),
    (lambda b, t: ["--rgb", _write(t / "big.png", (b.folder / "rgb.png").read_bytes()[:16]
                                   + (20000).to_bytes(4, "big") * 2
                                   + (b.folder / "rgb.png").read_bytes()[24:])], ("big.png",)),
    (lambda b, t: ["--intrinsics", _write(t / "bomb.yaml", b"a: &a [1,1,1,1,1,1,1,1,1]\n"
                                          b"b: &b [*a,*a,*a,*a,*a,*a,*a,*a,*a]\n"
                                          b"c: [*b,*b,*b,*b,*b,*b,*b,*b,*b]\n")], ("bomb.yaml",)),
    (lambda b, t: ["--roi="], ("--roi",)),
    (lambda b, t: ["--threads", "-1"], ("--threads",)),
])
def test_the_reliability_issue_s_defects_stay_fixed(base, tmp_path, capsys, make, names):
    # Each defect the reliability issue listed, as a regression case (outputs, headers, YAML).
    extra = make(base, tmp_path)
    argv = _localize(base)
    for flag in ("--rgb", "--depth", "--intrinsics"):       # the case's own file replaces it
        if flag in extra:
            i = argv.index(flag)
            del argv[i:i + 2]
    line = one_line_error(capsys, main([*argv, *extra]))
    assert any(n in line for n in names), line
