"""Both sites and the link between them in one program, on one simulated clock (headless runs).

Each step is one remote control cycle: the remote ticks (its world advances by one cycle), the link's
clock advances by the same amount, the ground station reads what has arrived and sends heartbeats,
and the local predictive model, when there is one, runs its own cycle. Nothing passes between the two
sites but bytes on the link.
"""

from __future__ import annotations

import secrets
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from servo.calibration import Calibration
from sim.link.channel import LinkSettings
from sim.link.clock import SimClock
from sim.link.ground import GroundLink
from sim.link.log import SessionLog
from sim.link.protocol import Endpoint
from sim.link.transport import ZmqCarrier, in_process
from sim.remote import RemoteConfig, RemoteSite
from sim.render import Renderer, camera_renderer
from sim.site import SiteIO
from sim.world import World


@dataclass
class PairWatch:
    """What the ground made of the remote's stereo pairs over a stretch of link time."""

    rig: tuple[str, str]
    seconds: float
    pairs: list[int] = field(default_factory=list)  # each new pair's frame, as the ground had it
    both_came: set[int] = field(default_factory=set)  # the frames whose images of both cameras came down
    sent: int = 0  # the image sets the remote sent meanwhile

    @property
    def pairs_per_s(self) -> float:
        return len(self.pairs) / self.seconds

    @property
    def sent_per_s(self) -> float:
        return self.sent / self.seconds


class LinkedSites:
    def __init__(
        self,
        world: World,
        believed: Calibration,
        link: LinkSettings,
        config: RemoteConfig | None = None,
        seed: int = 0,
        renderer: Renderer | None = None,
        log_path: str | Path | None = None,
        local=None,
        transport: str = "in-process",
    ) -> None:
        self.clock = SimClock()
        self.settings = link
        key = secrets.token_bytes(32)  # both ends are built here, so is their key
        self._sockets: list[ZmqCarrier] = []
        if transport == "in-process":
            g, r = in_process(link, self.clock, seed)
        elif transport == "socket":
            # a real TCP connection on loopback, its delays still on the simulated clock; the remote
            # listens and the ground connects, as deployed (a connecting socket queues what it sends
            # until the connection stands, so the first command is not lost to the handshake)
            r = ZmqCarrier("tcp://127.0.0.1:*", True, link.uplink, self.clock, seed + 1)
            g = ZmqCarrier(r.address, False, link.downlink, self.clock, seed)
            self._sockets = [g, r]
        else:
            raise ValueError(f"transport is in-process or socket, not {transport!r}")
        self.ground = GroundLink(Endpoint(key, self.clock, g))
        if log_path is not None:
            self.ground.log = SessionLog(log_path, {"link": link.summary()})
        site = SiteIO(world, renderer or camera_renderer(world.model), believed)
        self.remote = RemoteSite(site, Endpoint(key, self.clock, r), config)
        self.local = local
        self.dt = self.remote.dt
        # what the ground's own loop does each cycle before it reads the link (a workstation's tick)
        self.ground_tick: Callable[[], None] | None = None

    def step(self) -> None:
        self.remote.tick()
        if self._sockets:
            time.sleep(0.001)  # the moment the bytes take across the socket
        self.clock.advance(self.dt)
        if self.ground_tick is not None:
            self.ground_tick()
        self.ground.poll()
        if self.local is not None:
            self.local.step(self.ground)

    def dispatch(self, spec) -> int:
        """Send ``spec`` to the remote and start predicting it on the local model at once."""
        if self.local is not None:
            self.local.dispatch(spec)
        return self.ground.dispatch(spec)

    def run_until(self, done: Callable[[], bool], timeout_s: float) -> bool:
        """Step until ``done()`` holds or ``timeout_s`` of link time has passed; whether it held."""
        end = self.clock.now() + timeout_s
        while self.clock.now() < end:
            self.step()
            if done():
                return True
        return False

    def run_for(self, seconds: float) -> None:
        self.run_until(lambda: False, seconds)

    def outage(self, seconds: float) -> None:
        """Both directions cut from now for ``seconds`` (in-process carrier): a link outage."""
        carrier = self.ground.endpoint.carrier
        carrier.out.cut(seconds)
        carrier.into.cut(seconds)

    def watch_pairs(self, rig: tuple[str, str], seconds: float) -> PairWatch:
        """Step for ``seconds``, noting each new stereo pair the ground has (``GroundLink.pair``), the
        frames whose two images both came down, and how many image sets the remote sent."""
        watch = PairWatch(rig, seconds)
        came: dict[int, set[str]] = {}
        cfg = self.remote.config
        per_set = len(set(cfg.cameras + cfg.telemetry_cameras))
        sent_before = self.remote.images_sent
        end = self.clock.now() + seconds
        while self.clock.now() < end:
            self.step()
            for m in self.ground.last_poll:
                if m.kind == "image" and m.body["camera"] in rig:
                    came.setdefault(m.body["frame"], set()).add(m.body["camera"])
            got = self.ground.pair(rig)
            if got is not None and (not watch.pairs or got[0].frame != watch.pairs[-1]):
                watch.pairs.append(got[0].frame)
        watch.both_came = {f for f, cams in came.items() if cams == set(rig)}
        watch.sent = (self.remote.images_sent - sent_before) // per_set
        return watch

    def close(self) -> None:
        if self.ground.log is not None:
            self.ground.log.close()
        for s in self._sockets:
            s.close()
