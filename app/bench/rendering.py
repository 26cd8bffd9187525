"""`teleservo bench sim`: rendering and physics speed on this machine, beside a supersampled peer."""

from __future__ import annotations

import statistics
import time

from app.bench.timing import median_ms
from sim.render import Renderer
from sim.world import World


def bench_sim(repeats: int = 30) -> tuple[dict, list[tuple[str, str, str]]]:
    world = World()
    world.reset("floppy")
    r = Renderer(world.model)
    frame = median_ms(lambda: r.render(world.data, "ext_left"), repeats)
    pair = median_ms(lambda: (r.render(world.data, "ext_left"), r.render(world.data, "ext_right")), repeats)
    # what a servo cycle has drawn (servo.regions): a quarter of the frame's pixels, in one region and
    # in eight (each region is a pass over the scene of its own)
    quarter = median_ms(lambda: r.render_regions(world.data, "ext_left", [(160, 120, 320, 240)]), repeats)
    eighths = [(80 * (i % 4) + 100, 60 * (i // 4) + 150, 80, 60) for i in range(8)]
    eight = median_ms(lambda: r.render_regions(world.data, "ext_left", eighths), repeats)
    r.close()
    # The peer: the same frame supersampled 2x, the antialiasing that multisampling would give.
    r2 = Renderer(world.model, supersample=2)
    supersampled = median_ms(lambda: r2.render(world.data, "ext_left"), max(5, repeats // 3))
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
        "render_ms_quarter_region": quarter,
        "render_ms_quarter_in_8_regions": eight,
        "physics_realtime_factor": rtf,
    }
    rows = [
        (
            "render, 640x480, one camera",
            f"{frame:.1f} ms",
            f"peer, 2x supersampled: {supersampled:.1f} ms ({supersampled / frame:.1f}x)",
        ),
        ("render, stereo pair", f"{pair:.1f} ms", f"{1000 / pair:.0f} stereo pairs/s"),
        (
            "render, a quarter of the frame as a region",
            f"{quarter:.1f} ms",
            f"the same pixels in 8 regions {eight:.1f} ms; the whole frame {frame:.1f} ms in the same run",
        ),
        ("physics, workcell alone", f"{rtf:.1f}x real time", f"timestep {1000 * world.timestep:.0f} ms"),
    ]
    return result, rows
