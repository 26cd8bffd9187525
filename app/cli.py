"""The `teleservo` command."""

from __future__ import annotations

import argparse
from pathlib import Path

from sim.scenarios import SCENARIOS
from sim.world_error import WorldErrorMagnitudes

WORLD_ERROR_HELP = (
    "the true world off its model, drawn from the seed: OBJECT_MM,OBJECT_DEG,GRASP_MM,GRASP_DEG "
    "(objects displaced and turned, the disk slipped in the gripper)"
)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="teleservo", description="Operator workstation for feature-based visual servoing")
    sub = p.add_subparsers(dest="command", required=True)
    _serve_args(sub)
    _cameras_args(sub)
    _remote_args(sub)
    _other_args(sub)
    return p


def _serve_args(sub) -> None:
    s = sub.add_parser("serve", help="start the workstation in the browser")
    s.add_argument("--host", default="127.0.0.1")
    s.add_argument("--port", type=int, default=8080)
    s.add_argument("--scenario", choices=("fixture", *SCENARIOS), default="fixture", help="the remote's scene")
    s.add_argument(
        "--delay", type=float, default=3.0, help="link delay each way, seconds (ROTEX flew 5-7 s round trips)"
    )
    s.add_argument("--jitter", type=float, default=0.0, help="extra delay each way, uniform in [0, JITTER] seconds")
    s.add_argument("--loss", type=float, default=0.0, help="probability that a message is lost, each way")
    s.add_argument("--remote", default=None, help="connect to `teleservo remote --listen ADDR` instead")
    s.add_argument("--seed", type=int, default=0, help="believed calibration and start pose (as the remote's)")
    s.add_argument("--key-file", type=Path, default=None, help="with --remote: the shared link key")
    s.add_argument("--log", type=Path, default=None, help="the session log (default: sessions/DATE-TIME.log)")
    s.add_argument(
        "--in-process", action="store_true", help="run the remote site in a thread of this process, not a child"
    )
    s.add_argument("--world-error", default=None, help=WORLD_ERROR_HELP)


def _remote_args(sub) -> None:
    r = sub.add_parser("remote", help="run the remote site in its own process, listening for a ground station")
    r.add_argument("--listen", required=True, help="ZeroMQ address, e.g. tcp://127.0.0.1:5555")
    r.add_argument("--key-file", type=Path, default=None, help="shared link key (default: $TELESERVO_LINK_KEY)")
    r.add_argument("--scene", choices=("fixture", *SCENARIOS), default="fixture")
    r.add_argument("--seed", type=int, default=0, help="start pose and believed-calibration seed")
    r.add_argument("--uplink-delay", type=float, default=0.0, help="seconds added to every command's flight")
    r.add_argument("--uplink-jitter", type=float, default=0.0)
    r.add_argument("--uplink-loss", type=float, default=0.0)
    r.add_argument("--rate", type=float, default=25.0, help="control cycles and stereo frames per second")
    r.add_argument("--world-error", default=None, help=WORLD_ERROR_HELP)
    r.add_argument(
        "--nice",
        type=int,
        default=None,
        help="the on-board loop's scheduling priority (default -10, where the system allows; 0 leaves it)",
    )
    r.add_argument(
        "--parent",
        type=int,
        default=None,
        help="end when the process with this id has ended, however it ended (the workstation that started it)",
    )
    r.add_argument(
        "--whole-frames",
        action="store_true",
        help="render the whole pair every servo cycle, not only where the trackers read (about 1.4x the render time)",
    )


def _cameras_args(sub) -> None:
    c = sub.add_parser("cameras", help="write every camera's image with the feature catalogue drawn on top")
    c.add_argument("--out", type=Path, required=True)
    c.add_argument("--scenario", choices=tuple(SCENARIOS), default="floppy")
    c.add_argument("--believed-seed", type=int, default=None, help="also draw a believed calibration (default errors)")


def _other_args(sub) -> None:
    ru = sub.add_parser("run", help="a scripted headless session (TOML): exit 0 when every operation ends as expected")
    ru.add_argument("script", type=Path)
    ru.add_argument("--report", type=Path, default=None, help="write the JSON report here")
    ru.add_argument("--plot", type=Path, default=None, help="write PNG plots of image error against time here")

    rp = sub.add_parser("replay", help="print what the operator saw during a logged session, and when")
    rp.add_argument("log", type=Path)
    rp.add_argument("--images", type=Path, default=None, help="also write each image as it arrived")
    rp.add_argument("--telemetry", action="store_true", help="list every telemetry message too")

    d = sub.add_parser("demo", help="a demo: the floppy insertion (guided in the page) or the ORU grasp, or --headless")
    d.add_argument("demo", choices=("floppy", "oru"))
    d.add_argument("--headless", action="store_true", help="play the guided steps as a simulated operator")
    d.add_argument("--seed", type=int, default=1, help="the world's errors and the operator's hand")
    d.add_argument("--delay", type=float, default=3.0, help="link delay each way, s")
    d.add_argument("--jitter", type=float, default=0.0, help="with --headless: extra delay each way, uniform in [0, S]")
    d.add_argument("--loss", type=float, default=0.0, help="with --headless: probability a message is lost, each way")
    d.add_argument("--report", type=Path, default=None)
    d.add_argument(
        "--phase1",
        choices=("servo", "look-then-move"),
        default="servo",
        help="phase 1 by the stereo servo, or by its peer: triangulate once, move open loop",
    )
    d.add_argument("--port", type=int, default=8080, help="the page's port, without --headless")

    from app.bench import SECTIONS

    b = sub.add_parser("bench", help="benchmarks against the paper's figures and peers")
    b.add_argument("sections", nargs="*", choices=[[], *SECTIONS], metavar="SECTION", help=", ".join(SECTIONS))
    b.add_argument("--json", type=Path, default=None)
    b.add_argument("--seeds", type=int, default=10, help="servo: seeds at the default calibration error")
    b.add_argument("--minutes", type=float, default=30.0, help="soak (run only when named): how long")
    _workers_args(b, "demos, servo, session: ")

    c = sub.add_parser("campaign", help="a sweep of headless runs (TOML) to a table, a summary and a plot")
    c.add_argument("campaign", type=Path)
    c.add_argument("--out", type=Path, default=None, help="where the table, summary and plot go (default: the file's)")
    _workers_args(c, "")


def _workers_args(p: argparse.ArgumentParser, which: str) -> None:
    from app.campaign.pool import cores

    p.add_argument(
        "--workers",
        type=int,
        default=cores(),
        help=f"{which}runs spread over N processes (default: the cores, here {cores()})",
    )
    p.add_argument(
        "--ray",
        default=None,
        metavar="ADDRESS",
        help=f"{which}runs as Ray tasks on the cluster at HOST:PORT, or 'local' to start one here (needs .[cluster])",
    )


def main(argv: list[str] | None = None) -> int:
    p = _parser()
    args = p.parse_args(argv)
    return COMMANDS[args.command](p, args) or 0


def _serve(p: argparse.ArgumentParser, args: argparse.Namespace) -> int | None:
    import time

    from app.launch import serve

    if args.delay < 0 or args.jitter < 0:
        p.error("--delay and --jitter must be >= 0 s")
    if not 0 <= args.loss < 1:
        p.error("--loss must be a probability in [0, 1)")
    log = args.log or Path("sessions") / time.strftime("%Y%m%d-%H%M%S.log")
    try:
        serve(
            args.host,
            args.port,
            args.scenario,
            args.delay,
            args.remote,
            args.seed,
            args.key_file,
            log,
            jitter_s=args.jitter,
            loss=args.loss,
            in_process=args.in_process,
            world_error=str(WorldErrorMagnitudes.parse(args.world_error)) if args.world_error else None,
        )
    except ValueError as e:
        p.error(str(e))
    return None


def _remote(p: argparse.ArgumentParser, args: argparse.Namespace) -> int | None:
    from sim.link.channel import DirectionSettings
    from sim.remote import RemoteConfig
    from sim.remote_process import RemoteSetup, serve_remote

    try:
        uplink = DirectionSettings(args.uplink_delay, args.uplink_jitter, args.uplink_loss)
        setup = RemoteSetup(
            args.listen,
            args.scene,
            args.seed,
            uplink=uplink,
            key_file=args.key_file,
            config=RemoteConfig(rate_hz=args.rate, render_regions=not args.whole_frames),
            world_error=WorldErrorMagnitudes.parse(args.world_error) if args.world_error else None,
            parent=args.parent,
            **({"nice": args.nice} if args.nice is not None else {}),
        )
        serve_remote(setup)
    except ValueError as e:
        p.error(str(e))
    return None


def _run(p: argparse.ArgumentParser, args: argparse.Namespace) -> int | None:
    from app.session.run import run

    return run(args.script, args.report, args.plot)


def _demo(p: argparse.ArgumentParser, args: argparse.Namespace) -> int | None:
    from app.demo.run import main as demo

    if args.delay < 0 or args.jitter < 0:
        p.error("--delay and --jitter must be >= 0 s")
    if not 0 <= args.loss < 1:
        p.error("--loss must be a probability in [0, 1)")
    if (args.jitter or args.loss) and not args.headless:
        p.error("--jitter and --loss are for --headless (the page's link: teleservo serve --jitter --loss)")
    return demo(
        args.demo,
        args.headless,
        args.seed,
        args.delay,
        args.report,
        args.phase1,
        port=args.port,
        jitter_s=args.jitter,
        loss=args.loss,
    )


def _replay(p: argparse.ArgumentParser, args: argparse.Namespace) -> int | None:
    from app.replay import replay

    try:
        replay(args.log, args.images, args.telemetry)
    except (OSError, ValueError) as e:
        print(f"teleservo replay: {e}")
        return 2
    return None


def _cameras(p: argparse.ArgumentParser, args: argparse.Namespace) -> int | None:
    from app.camera_check import write_camera_check

    for path in write_camera_check(args.out, args.scenario, args.believed_seed):
        print(path)
    return None


def _bench(p: argparse.ArgumentParser, args: argparse.Namespace) -> int | None:
    from app.bench import run_bench

    if args.seeds < 1:
        p.error("--seeds must be at least 1")
    if args.minutes <= 0:
        p.error("--minutes must be positive")
    if args.workers < 1:
        p.error("--workers must be at least 1")
    from app.campaign.pool import PoolError

    try:
        run_bench(
            list(args.sections), args.json, seeds=args.seeds, minutes=args.minutes, workers=args.workers, ray=args.ray
        )
    except PoolError as e:
        p.error(str(e))
    return None


def _campaign(p: argparse.ArgumentParser, args: argparse.Namespace) -> int | None:
    from app.campaign import load_campaign, run_campaign
    from app.campaign.pool import PoolError, check_ray_address
    from app.campaign.spec import CampaignError

    if args.workers < 1:
        p.error("--workers must be at least 1")
    try:
        campaign = load_campaign(args.campaign, args.out)
        if args.ray:
            check_ray_address(args.ray)
        rows = run_campaign(campaign, args.workers, args.ray)
    except (CampaignError, PoolError) as e:
        print(f"teleservo campaign: {e}")
        return 2
    return 0 if all(r["status"] != "crashed" for r in rows) else 1


COMMANDS = {
    "serve": _serve,
    "remote": _remote,
    "run": _run,
    "demo": _demo,
    "replay": _replay,
    "cameras": _cameras,
    "bench": _bench,
    "campaign": _campaign,
}
