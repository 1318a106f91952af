"""``stairloc bundle check``: does a bundle run right, and how fast, on this machine?

Runs every precision of every model the bundle's self-check covers on its reference images,
prints how much of the fp32 output each reproduces and its median time per inference, and says
whether the int8 models pass (the verdict is cached, as when a pipeline loads the bundle).
Exit status 0 when every model passes (or the bundle has no references), 1 when one fails.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from stairloc.inference.common.errors import InputError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bundle", help="check a bundle on this machine")
    bsub = p.add_subparsers(dest="bundle_command", required=True, metavar="SUBCOMMAND")
    c = bsub.add_parser("check", help="int8 against fp32 on the bundle's own reference images, "
                                      "and the speed of each model, on this CPU")
    c.add_argument("--bundle", default=None, metavar="DIR|default",
                   help="the bundle folder (default: the packaged default bundle)")
    c.add_argument("--repeat", type=int, default=5,
                   help="inferences per reference image for the timing (default 5)")
    c.add_argument("--threads", type=int, default=None, help="onnxruntime threads (default: all)")
    c.add_argument("--json", default=None, metavar="OUT.json")
    c.set_defaults(func=cmd_bundle_check)


def resolve_bundle(arg: str | None) -> Path:
    """``--bundle``: a folder, or 'default' / nothing for the packaged default bundle (the
    pipeline's own rule for that name)."""
    from stairloc.inference.pipeline import DEFAULT_BUNDLE_NAME, resolve_bundle_name

    return Path(resolve_bundle_name(arg or DEFAULT_BUNDLE_NAME))


def cmd_bundle_check(args: argparse.Namespace) -> int:
    from dataclasses import asdict

    from stairloc.benchmarks.machine import machine_line, machine_record
    from stairloc.inference.bundle import bundle_models, load_bundle
    from stairloc.inference.common.atomic import check_output_path, write_json_atomic
    from stairloc.inference.self_check import (
        INT8_MIN_SPEEDUP,
        cache_verdict,
        check_models,
        int8_pays,
        speed_summary,
        verdict_path,
    )

    if args.repeat < 1:
        raise InputError(f"--repeat {args.repeat}: expected at least 1")
    if args.threads is not None and args.threads < 1:
        raise InputError(f"--threads {args.threads}: expected at least 1")
    if args.json:
        check_output_path(args.json)
    root = resolve_bundle(args.bundle)
    bundle = load_bundle(root, "fp32", check_int8=False)
    manifest = bundle.manifest
    section = manifest.get("self_check")
    machine = machine_record()
    print(f"bundle {root} (manifest version {manifest.get('version', 1)}, default precision "
          f"{manifest.get('default_precision', 'fp32')})")
    print(f"on {machine_line(machine)}")
    if not section:
        print("no self-check references in this bundle (manifest version 1, or no int8 "
              "models): export it again with --int8 --calib to add them")
        return 0
    fp32_models = bundle_models(bundle)
    int8_models = bundle_models(load_bundle(root, "int8", check_int8=False))
    rows = check_models(root, fp32_models, "fp32", args.repeat, args.threads)
    rows += check_models(root, int8_models, "int8", args.repeat, args.threads)
    int8 = [r for r in rows if r.precision == "int8"]
    # The verdict a pipeline loads, as the loader measures it: timed at one thread, int8 and
    # fp32 in turn.
    loader_check = check_models(root, int8_models, "int8", fp32_twins=fp32_models)
    cache_verdict((root / "manifest.json").read_bytes(), root, loader_check)
    print(f"{'model':<10}{'precision':<11}{'fp32 reproduced':>17}{'own confirmed':>15}"
          f"{'needs':>7}{'ms/inference':>14}  verdict")
    for r in rows:
        verdict = "pass" if r.passed else "FAIL"
        print(f"{r.kind:<10}{r.precision:<11}{r.recall:>17.1%}{r.agreement:>15.1%}"
              f"{r.min_match:>7.0%}{r.ms:>14.1f}  {verdict}")
    failed = [r for r in int8 if not r.passed]
    if any(not r.passed for r in rows if r.precision == "fp32"):
        print("fp32 does not reproduce the bundle's own references on this CPU: the bundle "
              "or this onnxruntime differs from the build's")
    if failed:
        print("int8 fails on this CPU: a pipeline that loads this bundle runs it at fp32 "
              "(and refuses --precision int8)")
    else:
        print("int8 passes on this CPU")
    pays = int8_pays(loader_check)
    if pays is not None and manifest.get("default_precision") == "int8":
        print(f"speed at one thread, in turn on one input: {speed_summary(loader_check)}: "
              + ("int8 is the default here" if pays and not failed else
                 f"fp32 is the default here (int8 needs {INT8_MIN_SPEEDUP:g}x)" if not failed
                 else "fp32 is the default here"))
    if args.json:
        write_json_atomic(args.json, {
            "bundle": str(root), "manifest_version": manifest.get("version", 1),
            "rows": [{**asdict(r), "recall": r.recall, "agreement": r.agreement,
                      "passed": r.passed} for r in rows],
            "int8_passed": not failed, "int8_pays": pays, "verdict_cache": str(verdict_path(
                (root / "manifest.json").read_bytes())),
            "machine": machine, "repeat": args.repeat, "threads": args.threads})
    return 1 if failed or any(not r.passed for r in rows) else 0
