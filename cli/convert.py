"""``stairloc convert``: Pascal VOC XML or COCO JSON annotations -> a YOLO dataset."""

from __future__ import annotations

import argparse
import logging

log = logging.getLogger(__name__)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("convert", help="Pascal VOC XML or COCO JSON -> a YOLO dataset")
    p.add_argument("format", choices=["voc", "coco"])
    p.add_argument("--annotations", required=True,
                   metavar="XML_DIR|INSTANCES.json")
    p.add_argument("--images", required=True, metavar="DIR")
    p.add_argument("--out", required=True, metavar="DIR", help="writes labels/ and data.yaml")
    p.add_argument("--split", default="train", help="split name to write (default train)")
    p.add_argument("--names", default=None, metavar="A,B,...",
                   help="VOC: class names in id order (default: every name found, sorted)")
    p.set_defaults(func=cmd_convert)


def cmd_convert(args: argparse.Namespace) -> int:
    from stairloc.data.label_import import import_coco, import_voc

    if args.format == "voc":
        names = args.names.split(",") if args.names else None
        yaml_path, report = import_voc(args.annotations, args.images, args.out, names, args.split)
    else:
        yaml_path, report = import_coco(args.annotations, args.images, args.out, args.split)
    for line in report.lines():
        log.warning("%s", line)
    print(f"{report.images} image(s), {report.boxes} box(es) -> {yaml_path}"
          + (f" ({sum(report.problems.values())} item(s) skipped, see above)"
             if report.problems else ""))
    return 0
