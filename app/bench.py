"""`teleservo bench`: medians of repeated runs, printed beside their references and written as JSON."""

from __future__ import annotations

import json
import statistics
import time
from collections.abc import Callable
from pathlib import Path

from sim.render import Renderer
from sim.world import World


def _median_ms(fn: Callable[[], object], repeats: int, warmup: int = 3) -> float:
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return 1000 * statistics.median(times)


def bench_sim(repeats: int = 30) -> tuple[dict, list[tuple[str, str, str]]]:
    world = World()
    world.reset("floppy")
    r = Renderer(world.model)
    frame = _median_ms(lambda: r.render(world.data, "ext_left"), repeats)
    pair = _median_ms(lambda: (r.render(world.data, "ext_left"), r.render(world.data, "ext_right")), repeats)
    r.close()
    # The peer: the same frame supersampled 2x, the antialiasing that multisampling would give.
    r2 = Renderer(world.model, supersample=2)
    supersampled = _median_ms(lambda: r2.render(world.data, "ext_left"), max(5, repeats // 3))
    r2.close()
    factors = []
    for _ in range(5):
        world.reset("floppy")
        world.command_joint_velocity([0.2, -0.1, 0.1, 0.3, -0.2, 0.4])
        steps = int(1.0 / world.timestep)
        t = time.perf_counter()
        world.step(steps)
        factors.append(steps * world.timestep / (time.perf_counter() - t))
    rtf = statistics.median(factors)
    result = {
        "render_ms_per_frame": frame,
        "render_ms_per_stereo_pair": pair,
        "render_ms_per_frame_supersampled_2x": supersampled,
        "physics_realtime_factor": rtf,
    }
    rows = [
        (
            "render, 640x480, one camera",
            f"{frame:.1f} ms",
            f"peer, 2x supersampled: {supersampled:.1f} ms ({supersampled / frame:.1f}x)",
        ),
        ("render, stereo pair", f"{pair:.1f} ms", f"{1000 / pair:.0f} stereo pairs/s"),
        ("physics, workcell alone", f"{rtf:.1f}x real time", f"timestep {1000 * world.timestep:.0f} ms"),
    ]
    return result, rows


def _tracking() -> tuple[dict, list[tuple[str, str, str]]]:
    from app.bench_tracking import bench_tracking

    return bench_tracking()


def _servo(seeds: int = 10) -> tuple[dict, list[tuple[str, str, str]]]:
    from app.bench_servo import bench_servo

    return bench_servo(seeds=seeds, plot_path=Path(SERVO_PLOT), log=lambda _line: None)


def _link() -> tuple[dict, list[tuple[str, str, str]]]:
    from app.bench_link import bench_link

    return bench_link()


SERVO_PLOT = "bench_servo.png"
SECTIONS: dict[str, Callable[..., tuple[dict, list[tuple[str, str, str]]]]] = {
    "sim": bench_sim,
    "tracking": _tracking,
    "servo": _servo,
    "link": _link,
}


def run_bench(sections: list[str], json_path: Path | None, seeds: int = 10) -> dict:
    results: dict = {}
    for name in sections or list(SECTIONS):
        values, rows = SECTIONS[name](seeds) if name == "servo" else SECTIONS[name]()
        results.update(values)
        print(f"[{name}]")
        for what, ours, ref in rows:
            print(f"  {what:<36} {ours:>18}   {ref}")
    if json_path is not None:
        existing = json.loads(json_path.read_text()) if json_path.exists() else {}
        existing.update(results)
        json_path.write_text(json.dumps(existing, indent=2) + "\n")
    return results
