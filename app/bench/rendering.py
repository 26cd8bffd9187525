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
