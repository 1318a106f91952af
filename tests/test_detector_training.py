"""Detector training: a tiny model overfits, --resume continues exactly, a 2-process DDP step
equals one process on the whole batch, torchrun runs the CLI, losses assign targets as YOLOv5."""

from __future__ import annotations

import os
import socket
import subprocess
import sys

import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("kornia")

from stairloc.data.loader import collate_train  # noqa: E402
from stairloc.training.evaluate import evaluate  # noqa: E402
from stairloc.training.train_config import LossConfig  # noqa: E402
from stairloc.training.trainer import TrainArgs, Trainer, train  # noqa: E402
from stairloc.training.yolo_loss import YoloLoss  # noqa: E402
from stairloc.training.yolo_model import YoloV5, load_arch  # noqa: E402

from yolo_helpers import fast_hyp, make_dataset  # noqa: E402


def test_tiny_model_overfits_a_handful_of_images(tmp_path):
    torch.manual_seed(0)
    data = make_dataset(tmp_path / "ds", n=8, size=128)
    args = TrainArgs(data=str(data), img=128, epochs=1, batch=8, workers=0,
                     hyp=str(fast_hyp(tmp_path / "hyp.yaml", 8)), out=str(tmp_path / "run"))
    tr = Trainer(args)
    before = evaluate(tr.model, tr.train_items, 128, tr.device, loss_fn=tr.loss_fn)
    images, targets = collate_train([tr.dataset[i] for i in range(8)])
    for it in range(160):
        parts = tr.forward_backward(images, targets, torch.Generator().manual_seed(it))
        tr.optimizer_step()
    m = evaluate(tr.model, tr.train_items, 128, tr.device, loss_fn=tr.loss_fn)
    assert m["map50"] >= 0.9, m["map50"]
    assert m["per_class"][0]["recall"] > 0.8 and m["per_class"][1]["recall"] > 0.8
    # Validation losses on the (unaugmented) training images: they fall as the model learns,
    # to the order of the last training losses.
    for k, name in enumerate(("box", "obj", "cls")):
        val = m[f"val_{name}_loss"]
        assert 0 <= val < 0.5 * before[f"val_{name}_loss"], (name, val, before)
        assert val < 3 * float(parts[k]) + 0.01, (name, val, float(parts[k]))


def test_resume_gives_the_weights_of_an_uninterrupted_run(tmp_path):
    data = make_dataset(tmp_path / "ds", n=4, size=64)
    common = dict(data=str(data), img=64, epochs=2, batch=2, workers=0, seed=3)
    full = train(TrainArgs(**common, out=str(tmp_path / "full")))
    train(TrainArgs(**common, out=str(tmp_path / "cut"), stop_after=1))
    resumed = train(TrainArgs(data="", resume=str(tmp_path / "cut" / "last.pt"), workers=0))
    assert len(full["history"]) == len(resumed["history"]) == 2
    a = torch.load(tmp_path / "full" / "last.pt", weights_only=True)
    b = torch.load(tmp_path / "cut" / "last.pt", weights_only=True)
    assert a["epoch"] == b["epoch"] == 1
    for key in ("model", "ema"):
        for name, value in a[key].items():
            assert torch.equal(value, b[key][name]), f"{key}.{name} differs after resume"
    assert a["optimizer"]["state"].keys() == b["optimizer"]["state"].keys()
    assert full["history"][1]["box_loss"] == resumed["history"][1]["box_loss"]
    # The result names best.pt's epoch: the one of the highest fitness, whose metrics it holds.
    from stairloc.training.trainer import detection_fitness

    best = full["best"]
    assert best == max(full["history"], key=detection_fitness)
    saved = torch.load(tmp_path / "full" / "best.pt", weights_only=False)["info"]["metrics"]
    assert saved["map50"] == best["map50"] and saved["map50_95"] == best["map50_95"]
    # results.csv has the validation losses beside the training ones, every epoch.
    import csv

    rows = list(csv.DictReader((tmp_path / "full" / "results.csv").open()))
    assert len(rows) == 2
    for row in rows:
        for name in ("box", "obj", "cls"):
            assert float(row[f"val_{name}_loss"]) >= 0 and float(row[f"{name}_loss"]) >= 0


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _grads_of(args: TrainArgs, rank: int | None, world: int) -> list[torch.Tensor]:
    tr = Trainer(args)
    tr.model.train()
    tr.freeze_bn()
    images, targets = collate_train([tr.dataset[i] for i in range(4)])
    if rank is not None:  # this process's half of the batch, image indices renumbered
        per = 4 // world
        keep = (targets[:, 0] >= rank * per) & (targets[:, 0] < (rank + 1) * per)
        targets = targets[keep].clone()
        targets[:, 0] -= rank * per
        images = images[rank * per:(rank + 1) * per]
    tr.forward_backward(images, targets, torch.Generator().manual_seed(0))
    return [p.grad.detach().clone() for p in tr.model.parameters()]


def _ddp_worker(rank: int, world: int, port: int, args: TrainArgs, out: str) -> None:
    os.environ.update(MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port), WORLD_SIZE=str(world),
                      RANK=str(rank), LOCAL_RANK=str(rank))
    torch.manual_seed(0)  # the same initial weights in every process
    grads = _grads_of(args, rank, world)
    if rank == 0:
        torch.save(grads, out)
    torch.distributed.destroy_process_group()


def test_two_process_ddp_step_equals_one_process_on_the_whole_batch(tmp_path):
    data = make_dataset(tmp_path / "ds", n=4, size=64)
    args = TrainArgs(data=str(data), img=64, epochs=1, batch=4, workers=0, freeze_bn=True,
                     amp="off",
                     hyp=str(fast_hyp(tmp_path / "hyp.yaml", 4)), out=str(tmp_path / "run"))
    out = tmp_path / "ddp_grads.pt"
    torch.multiprocessing.spawn(_ddp_worker, args=(2, _free_port(), args, str(out)), nprocs=2,
                                join=True)
    ddp = torch.load(out, weights_only=True)
    torch.manual_seed(0)
    single = _grads_of(args, None, 1)
    assert len(ddp) == len(single)
    worst = max(float((a - b).abs().max()) for a, b in zip(ddp, single, strict=True))
    assert worst <= 1e-5, worst
    assert max(float(g.abs().max()) for g in single) > 1e-3  # the gradients are not all zero


@pytest.mark.slow
def test_torchrun_trains_with_two_cpu_processes(tmp_path):
    data = make_dataset(tmp_path / "ds", n=4, size=64)
    env = {**os.environ, "OMP_NUM_THREADS": "1"}  # the test's own cache folder (conftest)
    cmd = [sys.executable, "-m", "torch.distributed.run", "--nproc_per_node", "2",
           "--master_port", str(_free_port()), "-m", "stairloc", "train", "--data", str(data),
           "--img", "64", "--epochs", "1", "--batch", "4", "--workers", "0", "--out",
           str(tmp_path / "run")]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert (tmp_path / "run" / "last.pt").is_file() and (tmp_path / "run" / "best.pt").is_file()
    assert "trained ->" in proc.stdout


def test_target_assignment_follows_the_anchor_ratio_and_neighbour_rule():
    model = YoloV5(load_arch("yolov5n", 1))
    loss = YoloLoss(model, LossConfig())
    p = [torch.zeros(1, 3, 8, 8, 6), torch.zeros(1, 3, 4, 4, 6), torch.zeros(1, 3, 2, 2, 6)]
    # One box at the P3 cell (2, 3) + (0.3, 0.7): nearest neighbours are left (x frac < 0.5)
    # and below (y frac > 0.5); 16 x 16 px at 64 px = 2 x 2 cells at stride 8.
    t = torch.tensor([[0, 0, (2.3) / 8, (3.7) / 8, 16 / 64, 16 / 64]])
    _, a, gj, gi, tbox, _, _ = loss._assign(p[0], t, 0)
    anchor_px = (model.detect.anchors[0] * 8).tolist()  # (10,13), (16,30), (33,23)
    ok = [max(16 / w, w / 16, 16 / h, h / 16) < 4 for w, h in anchor_px]
    assert sorted(set(a.tolist())) == [i for i, k in enumerate(ok) if k]
    cells = {(int(x), int(y)) for x, y in zip(gi, gj, strict=True)}
    assert cells == {(2, 3), (1, 3), (2, 4)}
    assert torch.allclose(tbox[(gi == 2) & (gj == 3)][0, :2], torch.tensor([0.3, 0.7]))
    # a 200 px box is too large for every P3 anchor
    big = torch.tensor([[0, 0, 0.5, 0.5, 200 / 64, 200 / 64]])
    assert len(loss._assign(p[0], big, 0)[0]) == 0
    total, parts = loss(p, t, 64)
    assert torch.isfinite(total) and parts.shape == (3,)


def test_unmatched_elongated_targets_get_their_closest_anchor_only_when_asked():
    model = YoloV5(load_arch("yolov5n", 1))
    p = [torch.zeros(1, 3, 40, 40, 6), torch.zeros(1, 3, 20, 20, 6), torch.zeros(1, 3, 10, 10, 6)]
    # A brink strip 144 x 6 px at 320 px: every anchor is off by more than 4x in w or h.
    strip = torch.tensor([[0, 0, 0.5, 0.5, 144 / 320, 6 / 320]])
    square = torch.tensor([[0, 0, 0.3, 0.3, 40 / 320, 40 / 320]])
    both = torch.cat([strip, square])
    plain = YoloLoss(model, LossConfig())
    assert sum(len(plain._assign(x, strip, i)[0]) for i, x in enumerate(p)) == 0
    fallback = YoloLoss(model, LossConfig(assign_unmatched=True))
    forced = fallback._closest_anchors(p, both)
    # The strip's closest anchor: the smallest worst ratio over the 9 anchors.
    anchors_px = [(a * s).tolist() for a, s in zip(model.detect.anchors, (8, 16, 32),
                                                    strict=True)]
    worst = [[max(144 / w, w / 144, 6 / h, h / 6) for w, h in lvl] for lvl in anchors_px]
    level, anchor = divmod(min(range(9), key=lambda k: worst[k // 3][k % 3]), 3)
    assert [int(f[0]) for f in forced] == [anchor if i == level else -1 for i in range(3)]
    assert all(int(f[1]) == -1 for f in forced)  # the square matches normally: nothing forced
    a = fallback._assign(p[level], strip, level, forced[level][:1])[1]
    assert len(a) >= 1 and set(a.tolist()) == {anchor}
    # Targets that match within anchor_t are assigned exactly as without the option.
    for i, x in enumerate(p):
        got, ref = fallback._assign(x, square, i, forced[i][1:]), plain._assign(x, square, i)
        assert all(torch.equal(g, r) for g, r in zip(got, ref, strict=True))
    total, _ = fallback(p, both, 320)
    assert torch.isfinite(total)


def test_warmup_accumulate_ramps_the_batches_per_step_like_yolov5(tmp_path):
    data = make_dataset(tmp_path / "ds", n=4, size=64)
    hyp = tmp_path / "hyp.yaml"
    hyp.write_text("nbs: 8\nwarmup_accumulate: true\n")
    tr = Trainer(TrainArgs(data=str(data), img=64, epochs=1, batch=2, workers=0, hyp=str(hyp),
                           out=str(tmp_path / "run")))
    assert tr.accumulate == 4
    ramp = [tr._accumulate_at(ni, 9) for ni in range(12)]
    assert ramp[0] == 1 and ramp[-3:] == [4, 4, 4] and ramp == sorted(ramp)
    hyp.write_text("nbs: 8\n")
    plain = Trainer(TrainArgs(data=str(data), img=64, epochs=1, batch=2, workers=0,
                              hyp=str(hyp), out=str(tmp_path / "run2")))
    assert [plain._accumulate_at(ni, 9) for ni in range(12)] == [4] * 12
