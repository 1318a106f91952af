"""Training killed at any point, then resumed: the same epochs, last.pt and best.pt present,
no partial checkpoint files left."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

torch = pytest.importorskip("torch")

from stairloc.training import trainer as trainer_module  # noqa: E402
from stairloc.training.trainer import TrainArgs, train, train_resumable  # noqa: E402

from yolo_helpers import make_dataset  # noqa: E402


class _Killed(BaseException):
    """Stands for SIGKILL inside the process: nothing after it runs."""


def _no_val_dataset(root):
    """A dataset without a val split: fitness is then minus the training loss, which improves
    every epoch, so every epoch writes best.pt and last.pt."""
    data = make_dataset(root, n=4, size=64)
    data.write_text(data.read_text().replace("val: train/images\n", ""))
    return data


def _best_epoch(path) -> int:
    return int(torch.load(path, weights_only=True)["info"]["epochs"])


def test_a_kill_between_the_two_checkpoint_writes_keeps_best_pt(tmp_path, monkeypatch):
    data = _no_val_dataset(tmp_path / "ds")
    args = TrainArgs(data=str(data), img=64, epochs=3, batch=2, workers=0, seed=1,
                     out=str(tmp_path / "run"))
    real_save = trainer_module.save_checkpoint
    calls = []

    def save(path, payload):
        calls.append(path.name)
        if payload["info"]["epochs"] == 2 and len([c for c in calls if c]) == 3:
            raise _Killed   # epoch 2's first write done, its second not
        real_save(path, payload)

    monkeypatch.setattr(trainer_module, "save_checkpoint", save)
    with pytest.raises(_Killed):
        train(args)
    monkeypatch.setattr(trainer_module, "save_checkpoint", real_save)
    history = train_resumable(args)
    assert [h["epoch"] for h in history] == [1, 2, 3]
    best = tmp_path / "run" / "best.pt"
    assert best.is_file()
    fitness = [-(h["box_loss"] + h["obj_loss"] + h["cls_loss"]) for h in history]
    assert _best_epoch(best) == 1 + max(range(3), key=fitness.__getitem__)


def test_partial_checkpoints_of_a_killed_write_are_removed_on_resume(tmp_path):
    data = _no_val_dataset(tmp_path / "ds")
    args = TrainArgs(data=str(data), img=64, epochs=2, batch=2, workers=0, seed=1,
                     out=str(tmp_path / "run"), stop_after=1)
    train(args)
    stale = [tmp_path / "run" / ".last.pt.x1y2.tmp", tmp_path / "run" / ".best.pt.abcd.tmp"]
    for p in stale:
        p.write_bytes(b"half a checkpoint")
    train_resumable(TrainArgs(data=str(data), img=64, epochs=2, batch=2, workers=0, seed=1,
                              out=str(tmp_path / "run")))
    assert not any(p.exists() for p in stale)
    assert not list((tmp_path / "run").glob("*.tmp"))
    assert (tmp_path / "run" / "best.pt").is_file()


def _kill_fractions() -> list[float]:
    """Where in the run the SIGKILL lands (fractions of the whole run's time): three fixed
    points in CI; ``STAIRLOC_KILL_POINTS=N`` draws N (seeded) for the full run (the
    reliability issue asks for 20)."""
    n = int(os.environ.get("STAIRLOC_KILL_POINTS", "0") or 0)
    if n <= 0:
        return [0.35, 0.6, 0.85]
    import numpy as np

    return sorted(np.random.default_rng(20261216).uniform(0.05, 0.98, n).round(3).tolist())


def _train_cmd(data, out, *extra):
    return [sys.executable, "-m", "stairloc", "train", "--data", str(data), "--img", "64",
            "--epochs", "4", "--batch", "2", "--workers", "0", "--seed", "1", "--out",
            str(out), *extra]


_ENV = {**os.environ, "OMP_NUM_THREADS": "1"}


@pytest.fixture(scope="module")
def whole_run(tmp_path_factory):
    """The dataset and how long one uninterrupted run takes (seconds), measured once."""
    root = tmp_path_factory.mktemp("killrun")
    data = _no_val_dataset(root / "ds")
    t0 = time.perf_counter()
    subprocess.run(_train_cmd(data, root / "full"), env=_ENV, check=True, capture_output=True)
    return data, time.perf_counter() - t0


@pytest.mark.slow
@pytest.mark.parametrize("fraction", _kill_fractions())
def test_sigkill_then_resume_finishes_the_run(tmp_path, fraction, whole_run):
    """A real SIGKILL at a point of the run (a fraction of how long the whole run takes)."""
    data, whole = whole_run
    env = _ENV

    def cmd(out, *extra):
        return _train_cmd(data, out, *extra)

    run = tmp_path / "run"
    proc = subprocess.Popen(cmd(run), env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    time.sleep(fraction * whole)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    finished = (run / "last.pt").is_file() and int(
        torch.load(run / "last.pt", weights_only=True)["epoch"]) == 3
    if not finished:   # killed before the last epoch's last.pt: resume (or start) the run
        # (killed before its first last.pt: the run starts again in its own folder)
        resume = cmd(run, "--resume") if (run / "last.pt").is_file() else cmd(run, "--exist-ok")
        done = subprocess.run(resume, env=env, capture_output=True, text=True)
        assert done.returncode == 0, done.stderr
    last = torch.load(run / "last.pt", weights_only=True)
    assert int(last["epoch"]) == 3 and len(last["history"]) == 4
    assert (run / "best.pt").is_file()
    assert not list(run.glob("*.tmp"))
    # The logs are the checkpoint's: every epoch's row, written before its last.pt.
    rows = (run / "results.csv").read_text().strip().splitlines()
    assert len(rows) == 1 + len(last["history"])
