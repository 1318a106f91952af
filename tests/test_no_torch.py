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
    # A shipped detector is scored without torch: stairloc val --bundle.
    import json, pathlib, tempfile, cv2
    root = pathlib.Path(tempfile.mkdtemp())
    (root / "images").mkdir(); (root / "labels").mkdir()
    cv2.imwrite(str(root / "images" / "a.png"), f.rgb[:, :, ::-1])
    (root / "labels" / "a.txt").write_text("1 0.5 0.6 0.5 0.4\\n")
    (root / "data.yaml").write_text("path: .\\ntrain: images\\nval: images\\n"
                                    "names: [stair_down, stair_up]\\n")
    assert main(["val", "--data", str(root / "data.yaml"), "--bundle", "default",
                 "--json", str(root / "val.json")]) == 0
    assert json.loads((root / "val.json").read_text())["images"] == 1
    assert not any(n.split(".")[0] in NoTorch.BLOCKED for n in sys.modules), "torch got in"
    print(len(names), "modules")
""")


def test_inference_imports_and_runs_without_torch():
    p = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True,
                       timeout=300)
    assert p.returncode == 0, p.stderr
    assert int(p.stdout.strip().splitlines()[-1].split()[0]) >= 40  # modules, all packages
    assert "this command needs torch" in p.stderr
