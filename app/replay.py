"""`teleservo replay LOG`: what the operator saw during a session, and when.

Reads a session log and prints its timeline on the ground station's clock: each image as it arrived
(its frame id, when the remote took it and how long it flew), operation starts and results, the
remote's notes and the commands sent. With ``--images DIR`` it also writes each image as the
operator received it, named by arrival time.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from sim.link.log import Record, read_header, read_log


@dataclass(frozen=True)
class Seen:
    at: float  # ground clock
    text: str
    image: tuple[str, int, bytes] | None = None  # camera, frame, JPEG


def timeline(path: str | Path) -> Iterator[Seen]:
    for r in read_log(path):
        yield _describe(r)


def _describe(r: Record) -> Seen:
    b = r.body
    flight = r.at - r.sent
    if r.direction == "ground":  # the ground's own events: the link lost and back, a remote restarted
        return Seen(r.at, f"ground: {b['text']}")
    if r.direction == "up":
        what = f"sent {r.kind}"
        if r.kind == "dispatch":
            what += f" op {b['op']}: {b['spec']['kind']}"
        return Seen(r.at, what)
    if r.kind == "image":
        text = f"image {b['camera']} frame {b['frame']} (taken at {b['sim_time_s']:.2f} s, {flight:.2f} s in flight)"
        return Seen(r.at, text, (b["camera"], b["frame"], b["jpeg"]))
    if r.kind == "result":
        text = f"result op {b['op']}: {b['status']}"
        if b.get("reason"):
            text += f" - {b['reason']}"
        text += f" ({b['cycles']} cycles, {b['sim_time_s']:.1f} s, {b['final_image_error_px']:.3f} px)"
        return Seen(r.at, text)
    if r.kind == "started":
        return Seen(r.at, f"op {b['op']} started on the remote ({flight:.2f} s ago)")
    if r.kind == "note":
        return Seen(r.at, f"remote: {b['text']}")
    if r.kind == "telemetry":
        errs = b.get("image_error_px") or []
        tail = f", image error {errs[-1]:.2f} px" if errs else ""
        return Seen(r.at, f"telemetry at {b['sim_time_s']:.2f} s{tail}")
    return Seen(r.at, r.kind)


def _link_text(header: dict) -> str:
    """The link's settings as the header holds them: both directions, or the delay each way."""
    link = header.get("link")
    if isinstance(link, dict) and "uplink" in link:

        def one(d: dict) -> str:
            return (
                f"{d.get('delay_s', 0):.2f} s"
                + (f" + up to {d['jitter_s']:.2f} s" if d.get("jitter_s") else "")
                + (f", {100 * d['loss']:.0f} % lost" if d.get("loss") else "")
            )

        return f"uplink {one(link['uplink'])}, downlink {one(link['downlink'])}"
    if "delay_s" in header:
        extra = f", remote {header['remote']}" if header.get("remote") else ", remote in this process"
        return (
            f"{header['delay_s']:.2f} s each way" + extra + (f", scene {header['scene']}" if "scene" in header else "")
        )
    return "settings not recorded"


def replay(path: str | Path, images: Path | None = None, telemetry: bool = False) -> int:
    header = read_header(path)
    print(f"session log {path}: link {_link_text(header)}; times from the session's start")
    if images is not None:
        images.mkdir(parents=True, exist_ok=True)
    n = 0
    start = None
    for s in timeline(path):
        start = s.at if start is None else start
        if s.text.startswith("telemetry") and not telemetry:
            continue
        print(f"{s.at - start:9.2f} s  {s.text}")
        if s.image is not None and images is not None:
            cam, frame, jpeg = s.image
            (images / f"{s.at - start:09.3f}_{cam}_frame{frame}.jpg").write_bytes(jpeg)
        n += 1
    return n
