"""The inference package, the synthetic scenes and the CLI work where torch cannot be imported."""

import subprocess
import sys
import textwrap

SCRIPT = textwrap.dedent("""
    import importlib, pkgutil, sys

    class NoTorch:
        BLOCKED = ("torch", "torchvision", "kornia", "skimage")
        def find_spec(self, name, path=None, target=None):
            if name.split(".")[0] in self.BLOCKED:
                raise ImportError(f"{name} is blocked in this test")
            return None

    sys.meta_path.insert(0, NoTorch())
    import stairloc.cli, stairloc.inference, stairloc.data.synth
    names = []
    for pkg in (stairloc.inference, stairloc.data.synth, stairloc.cli):
        for m in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + "."):
            importlib.import_module(m.name)
            names.append(m.name)
    assert not any(n.split(".")[0] in NoTorch.BLOCKED for n in sys.modules), "torch got in"

    from stairloc.data.synth.render import CameraSpec, render
    from stairloc.data.synth.staircase import StairSpec
    from stairloc.inference.geometry.gravity import ground_frame_from_gravity
    from stairloc.inference.pipeline import Pipeline
    f = render(StairSpec("up", origin_xy=(0.0, 2.0)), CameraSpec())
    r = Pipeline.from_files().localize(f.rgb, f.depth, f.intrinsics,
                                       frame=ground_frame_from_gravity(f.gravity_camera, 0.7))
    assert r.detected and r.estimate.direction == "up", r.reason
    from stairloc.cli import main
    code = main(["export", "mlsd", "--weights", "x.pth", "--out", "y.onnx"])
    assert code == 2
    print(len(names), "modules")
""")


def test_inference_imports_and_runs_without_torch():
    p = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True,
                       timeout=300)
    assert p.returncode == 0, p.stderr
    assert int(p.stdout.split()[0]) >= 40  # every module of the three packages
    assert "this command needs torch" in p.stderr
