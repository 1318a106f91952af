"""``stairloc bench soak``: memory and latency over a run, on a tiny run (the real one is a
benchmark: 10,000 frames)."""

from __future__ import annotations

import json

import numpy as np

from stairloc.benchmarks.soak import format_soak, rss_mb, soak
from stairloc.cli import main
from stairloc.inference.pipeline import Pipeline

from conftest import one_line_error


class _Leaky:
    """A pipeline stand-in that keeps 8 MiB of every frame and gets slower: what the soak is
    there to catch. Frame n takes n / 10 times its own localization time longer (4x by frame
    40), so the slowdown stands out however busy or fast the machine is."""

    def __init__(self, real: Pipeline) -> None:
        self.real, self.kept, self.n = real, [], 0

    def localize(self, *frame):
        import time

        self.kept.append(np.ones(2**20))             # 8 MiB a frame, never freed
        self.n += 1
        t0 = time.perf_counter()
        result = self.real.localize(*frame)
        time.sleep(0.1 * self.n * (time.perf_counter() - t0))
        return result


def _frames():
    from stairloc.benchmarks.latency import _frames as render

    return render(2, 0)


def test_a_steady_pipeline_passes_and_a_leaky_one_fails():
    frames = _frames()
    steady = soak(Pipeline(), frames, 40, window=10, sample_every=5, progress=False)
    assert steady["frames"] == 40 and steady["non_finite_results"] == 0
    assert steady["verdict"]["all_results_finite"]
    assert abs(steady["rss_mb"]["growth"]) < 0.05
    assert len(steady["rss_mb"]["samples"]) == 1 + 40 // 5
    leaky = soak(_Leaky(Pipeline()), frames, 40, window=10, sample_every=5, progress=False)
    # 30 frames after the first window keep 240 MiB more.
    assert leaky["rss_mb"]["end"] - leaky["rss_mb"]["after_first_window"] > 200
    assert not leaky["verdict"]["rss_growth_below_5pct"]
    assert not leaky["verdict"]["latency_within_10pct"]
    table = format_soak(leaky)
    assert "| memory growth after the first window |" in table and "| NO |" in table


def test_rss_is_this_process_in_mib():
    before = rss_mb()
    # 256 MiB, touched: above glibc's largest mmap threshold, so fresh pages, not reused ones.
    block = np.ones(2**25)
    assert rss_mb() - before > 200
    del block


def test_cli_soak_writes_its_record(tmp_path, capsys):
    out = tmp_path / "soak.json"
    assert main(["bench", "soak", "--frames", "6", "--distinct", "2", "--window", "2",
                 "--bundle", "default", "--json", str(out)]) == 0
    record = json.loads(out.read_text())
    assert record["frames"] == 6 and record["distinct_frames"] == 2
    assert record["machine"]["cpu"]
    assert "| frames (2 distinct, cycled) | 6 |" in capsys.readouterr().out
    line = one_line_error(capsys, main(["bench", "soak", "--frames", "0"]))
    assert "--frames" in line
