"""``pip install .`` without extras: only the runtime dependencies, and the robot's commands
(synth, localize --bundle, demo) work in that environment. Builds a fresh venv (slow; CI runs
it)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import venv
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
RUNTIME = {"numpy", "opencv-python-headless", "onnxruntime", "pyyaml", "tqdm"}


def _run(cmd, **kw):
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=900, **kw)
    assert p.returncode == 0, f"{cmd}\n{p.stdout[-1500:]}\n{p.stderr[-3000:]}"
    return p


@pytest.mark.slow
def test_base_install_has_no_torch_and_runs_the_robot_commands(tmp_path):
    pytest.importorskip("torch")  # to build the bundle the fresh venv will load
    from stairloc.export.bundle import export_bundle

    from yolo_helpers import rigged_checkpoint

    bundle = tmp_path / "bundle"
    export_bundle(rigged_checkpoint(tmp_path / "d.pt"), bundle)

    env_dir = tmp_path / "venv"
    venv.EnvBuilder(with_pip=True).create(env_dir)
    py = env_dir / "bin" / "python"
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    _run([str(py), "-m", "pip", "install", "--quiet", str(REPO)], env=env, cwd=tmp_path)
    listed = json.loads(_run([str(py), "-m", "pip", "list", "--format", "json"], env=env).stdout)
    names = {d["name"].lower() for d in listed} - {"pip", "setuptools", "wheel", "stairloc"}
    assert "torch" not in names and "kornia" not in names and "onnx" not in names
    probe = tmp_path / "requires.py"
    probe.write_text("import importlib.metadata as m, json, re\n"
                     "reqs = [r for r in m.requires('stairloc') if 'extra ==' not in r]\n"
                     "print(json.dumps([re.match(r'[A-Za-z0-9_.-]+', r).group(0).lower() "
                     "for r in reqs]))\n")
    assert set(json.loads(_run([str(py), str(probe)], env=env).stdout)) == RUNTIME
    _run([str(py), "-c", "import importlib.util, sys; "
          "sys.exit(importlib.util.find_spec('torch') is not None)"], env=env)
    stairloc = env_dir / "bin" / "stairloc"
    _run([str(stairloc), "synth", "--config", "indoor", "--out", str(tmp_path / "synth"),
          "--n", "1", "--no-pcd"], env=env, cwd=tmp_path)
    frame = tmp_path / "synth"
    rgb = next((frame / "rgb").glob("*.png"))
    depth = next((frame / "depth").glob("*.png"))
    intr = frame / "intrinsics.yaml"
    out = tmp_path / "loc.json"
    _run([str(stairloc), "localize", "--rgb", str(rgb), "--depth", str(depth), "--intrinsics",
          str(intr), "--bundle", str(bundle), "--json", str(out)], env=env, cwd=tmp_path)
    assert json.loads(out.read_text())["models"]["bundle"] == str(bundle)
    if (REPO / "bundles" / "default" / "manifest.json").is_file():
        # The shipped default bundle is installed with the package and used without --bundle.
        _run([str(stairloc), "localize", "--rgb", str(rgb), "--depth", str(depth),
              "--intrinsics", str(intr), "--json", str(out)], env=env, cwd=tmp_path)
        rec = json.loads(out.read_text())
        assert "site-packages" in rec["models"]["bundle"]
        assert rec["models"]["bundle"].endswith(os.path.join("bundles", "default"))
        assert rec["line_backend"] == "lsd" and rec["models"]["detector"] is not None
    demo = _run([str(stairloc), "demo", "--out", str(tmp_path / "demo")], env=env, cwd=tmp_path)
    assert "first step" in demo.stdout.lower() or "|" in demo.stdout
    p = subprocess.run([str(stairloc), "export", "detector", "--weights", "x.pt", "--out",
                        "y.onnx"], capture_output=True, text=True, env=env, cwd=tmp_path)
    assert p.returncode == 2 and "needs torch" in p.stderr and "Traceback" not in p.stderr
    assert sys.executable != str(py)
