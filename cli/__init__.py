"""The ``stairloc`` command line: one module per command group, each registering its subparser.

User mistakes (bad files, fields, arguments) print ``stairloc: error: ...`` on one line and exit
with status 2; a frame without a staircase is a normal result (exit 0, ``"detected": false``).
The command modules import only the standard library and :mod:`stairloc.inference.common` when
loaded; what a command needs (numpy, onnxruntime, torch) is imported when it runs, so the CLI
starts fast and commands that need torch say so on an install without it.
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Callable, Sequence
from typing import NoReturn

from stairloc import __version__
from stairloc.cli import (
    bench,
    bundle,
    convert,
    demo,
    detect,
    export,
    localize,
    models,
    nodes,
    synth,
    train,
)
from stairloc.inference.common.errors import StairlocError

#: Command groups in the order ``stairloc --help`` lists them: the robot's commands first, then
#: the renderer and benchmarks, then the detector's training and export.
COMMAND_GROUPS = (localize, nodes, demo, synth, bench, train, detect, convert, export, bundle,
                  models)


class _OneLineParser(argparse.ArgumentParser):
    """argparse, but a usage mistake is one line (naming the argument, pointing to --help),
    like every other user error, instead of the usage block and then the error."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"stairloc: error: {message} (see '{self.prog} --help')\n")


#: The flag of each library parameter a StairlocError may name, where it is not --<name>.
CLI_FLAGS = {"stride": "--vid-stride"}


def build_parser() -> argparse.ArgumentParser:
    parser = _OneLineParser(
        prog="stairloc", description="Staircase localization from one RGB-D camera.")
    parser.add_argument("--version", action="version", version=f"stairloc {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress (INFO)")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for group in COMMAND_GROUPS:
        group.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:        # --help, --version, or a usage error (already printed)
        return exc.code if isinstance(exc.code, int) else 2
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    for noisy in ("onnx_ir", "onnxscript", "torch.onnx"):
        logging.getLogger(noisy).setLevel(logging.WARNING)
    func: Callable[[argparse.Namespace], int] = args.func
    try:
        return func(args)
    except StairlocError as exc:
        flag = CLI_FLAGS.get(exc.option or "", f"--{(exc.option or '').replace('_', '-')}")
        print(f"stairloc: error: {exc.named(flag)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("stairloc: interrupted", file=sys.stderr)
        return 130
