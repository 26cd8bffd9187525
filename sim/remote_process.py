"""The remote site as its own process: `teleservo remote --listen ADDR`.

Builds the true world (a scenario, or the fixture experiment's start pose for a seed), the believed
calibration the on-board controller was given before launch (sampled from the same seed the ground
station uses), and a socket end of the link; then runs the site in real time until interrupted.
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from sim.calibration import believed_calibration
from sim.link.channel import DirectionSettings
from sim.link.clock import WallClock
from sim.link.protocol import Endpoint, load_key
from sim.link.transport import ZmqCarrier
from sim.priority import ONBOARD_NICE, raise_priority
from sim.remote import RemoteConfig, RemoteSite
from sim.render import Renderer, camera_renderer
from sim.site import SiteIO
from sim.world import World
from sim.world_error import WorldError, WorldErrorMagnitudes

SCENES = ("fixture", "home", "floppy", "oru")


@dataclass(frozen=True)
class RemoteSetup:
    listen: str
    scene: str = "fixture"
    seed: int = 0
    calibration_scale: float = 1.0
    uplink: DirectionSettings = field(default_factory=lambda: DirectionSettings(delay_s=0.0))
    config: RemoteConfig = field(default_factory=RemoteConfig)
    key_file: Path | None = None
    world_error: WorldErrorMagnitudes | None = None  # the true world off its model (drawn from the seed)
    nice: int = ONBOARD_NICE  # the loop's scheduling priority, where the system allows it
    parent: int | None = None  # a process whose end ends this site (the workstation that started it)


def build_world(scene: str, seed: int, world_error: WorldErrorMagnitudes | None = None) -> tuple[World, Renderer]:
    if scene == "fixture":
        from sim.experiment import Experiment

        ex = Experiment()
        ex.start_pose(np.random.default_rng(seed))  # leaves the world at that start pose
        return ex.world, ex.renderer
    world = World(error=WorldError.sample(seed, world_error) if world_error is not None else None)
    world.reset(scene, seed=seed)
    return world, camera_renderer(world.model)


def scene_resetter(world: World, seed: int) -> Callable[[str], str]:
    """How the wiring puts the site's world in another scene: the fixture at its start pose for the seed
    (computed once, with the experiment's world), the others at their keyframes."""
    starts: dict[str, np.ndarray] = {}

    def reset(name: str) -> str:
        if name not in SCENES:
            return f"unknown scene; known: {', '.join(SCENES)}"
        now = world.time  # the site's clock runs on through a change of scene (telemetry, the real-time loop)
        if name == "fixture":
            from sim.experiment import HEAD_TILT_DEG, SCENARIO, Experiment

            if "fixture" not in starts:
                ex = Experiment()
                starts["fixture"] = ex.start_pose(np.random.default_rng(seed))[0]
                ex.close()
            world.reset(SCENARIO)
            for head in ("left", "right"):
                world.place_head(head, 0.0, np.radians(HEAD_TILT_DEG))
            world.place_arm(starts["fixture"])
        else:
            world.reset(name, seed=seed)
        world.data.time = now
        return ""

    return reset


def serve_remote(setup: RemoteSetup, stop: threading.Event | None = None) -> None:
    key = load_key(setup.key_file)
    nice, priority = raise_priority(setup.nice, "on-board loop")  # before the renderer's threads exist
    world, renderer = build_world(setup.scene, setup.seed, setup.world_error)
    believed = believed_calibration(setup.seed, setup.calibration_scale)
    clock = WallClock()
    carrier = ZmqCarrier(setup.listen, True, setup.uplink, clock, setup.seed)
    remote = RemoteSite(
        SiteIO(world, renderer, believed),
        Endpoint(key, clock, carrier),
        setup.config,
        scene_resetter(world, setup.seed),
    )
    remote.nice = nice
    stop = stop or threading.Event()
    for sig in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, lambda *_: stop.set())
    if setup.parent is not None:
        watch_parent(setup.parent, stop)
    where = f"scene {setup.scene}, seed {setup.seed}; {priority}"
    print(f"teleservo remote site on {carrier.address} ({where})", flush=True)
    try:
        run_realtime(remote, stop)
    except KeyboardInterrupt:
        pass
    finally:
        remote.site.stop()
        carrier.close()


PARENT_POLL_S = 0.2


def watch_parent(pid: int, stop: threading.Event) -> threading.Thread:
    """Set ``stop`` once the process ``pid`` has ended, by any means (SIGKILL included, which it cannot
    announce): this process is then re-parented, and ``os.getppid`` no longer names it. Polled every
    ``PARENT_POLL_S``, so the site stops well within a second of its workstation."""

    def watch() -> None:
        while not stop.is_set():
            if os.getppid() != pid:
                stop.set()
                with contextlib.suppress(OSError):  # its output went to the workstation, which may have closed it
                    print(f"the workstation (process {pid}) has ended: the remote site stops", flush=True)
                return
            time.sleep(PARENT_POLL_S)

    t = threading.Thread(target=watch, name="parent watch", daemon=True)
    t.start()
    return t


def start_in_thread(
    scene: str,
    seed: int,
    endpoint: Endpoint,
    stop: threading.Event,
    config: RemoteConfig | None = None,
    world_error: str | None = None,
) -> tuple[threading.Thread, list[RemoteSite]]:
    """The remote site in a thread of this process (`teleservo serve` without --remote).

    The world and its renderer are built inside the thread: a GL context belongs to the thread that
    made it. The list receives the site once it is built (for status; nothing crosses but the link).
    """
    built: list[RemoteSite] = []

    def main() -> None:
        mags = WorldErrorMagnitudes.parse(world_error) if world_error else None
        world, renderer = build_world(scene, seed, mags)
        remote = RemoteSite(
            SiteIO(world, renderer, believed_calibration(seed)), endpoint, config, scene_resetter(world, seed)
        )
        built.append(remote)
        try:
            run_realtime(remote, stop)
        finally:
            remote.site.stop()
            renderer.close()

    thread = threading.Thread(target=main, name="remote site", daemon=True)
    thread.start()
    return thread, built


MAX_HOLD_S = 0.25  # a cycle that ran this long holds its command no longer: the world then falls behind


def run_realtime(remote: RemoteSite, stop: threading.Event, window: int = 50) -> None:
    """Run the site in real time until ``stop`` is set: the world keeps the wall clock.

    The control loop runs at the rate the machine sustains, up to its configured rate. Each cycle's
    command is held until the next cycle starts: one period when the cycle fits in it, and when it
    overran, as long as it took, so the world's time catches up with the wall clock instead of the
    world waiting for its computer (a robot does not stop while its controller thinks). Only a cycle
    longer than ``MAX_HOLD_S`` leaves the world behind; ``realtime_factor`` (site seconds per wall
    second over the last ``window`` cycles) and ``loop_hz`` say how it went.
    """
    marks: deque[tuple[float, float]] = deque(maxlen=window)
    wall0, sim0 = time.monotonic(), remote.site.time
    while not stop.is_set():
        start = time.monotonic()
        # where the world should be when this cycle's command ends: a period from now, on the wall clock
        behind = (start - wall0) - (remote.site.time - sim0)
        hold = min(max(remote.dt, behind + remote.dt), MAX_HOLD_S)
        remote.tick(hold)
        now = time.monotonic()
        marks.append((now, remote.site.time))
        if len(marks) > 1:
            (w0, s0), (w1, s1) = marks[0], marks[-1]
            remote.realtime_factor = (s1 - s0) / (w1 - w0)
            remote.loop_hz = (len(marks) - 1) / (w1 - w0)
        wait = start + remote.dt - now
        if wait > 0:
            time.sleep(wait)
