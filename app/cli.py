"""The `teleservo` command."""

from __future__ import annotations

import argparse
from pathlib import Path

from sim.scenarios import SCENARIOS


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="teleservo", description="Operator workstation for feature-based visual servoing")
    sub = p.add_subparsers(dest="command", required=True)

    s = sub.add_parser("serve", help="start the workstation in the browser")
    s.add_argument("--host", default="127.0.0.1")
    s.add_argument("--port", type=int, default=8080)
    s.add_argument("--scenario", choices=tuple(SCENARIOS), default="floppy")

    c = sub.add_parser("cameras", help="write every camera's image with the feature catalogue drawn on top")
    c.add_argument("--out", type=Path, required=True)
    c.add_argument("--scenario", choices=tuple(SCENARIOS), default="floppy")
    c.add_argument("--believed-seed", type=int, default=None, help="also draw a believed calibration (default errors)")

    from app.bench import SECTIONS

    b = sub.add_parser("bench", help="benchmarks against the paper's figures and peers")
    b.add_argument("sections", nargs="*", choices=[[], *SECTIONS], metavar="SECTION", help=", ".join(SECTIONS))
    b.add_argument("--json", type=Path, default=None)
    b.add_argument("--seeds", type=int, default=10, help="servo: seeds at the default calibration error")

    args = p.parse_args(argv)
    if args.command == "serve":
        from app.serve import serve

        serve(args.host, args.port, args.scenario)
    elif args.command == "cameras":
        from app.camera_check import write_camera_check

        for path in write_camera_check(args.out, args.scenario, args.believed_seed):
            print(path)
    elif args.command == "bench":
        from app.bench import run_bench

        if args.seeds < 1:
            p.error("--seeds must be at least 1")
        run_bench(list(args.sections), args.json, seeds=args.seeds)
    return 0
