"""`teleservo bench tracking`: the tracker's speed against the paper's Sparc 2 and OpenCV, and its accuracy.

Windows are placed from the catalogue and the true cameras (a benchmark is a report: it may know
where things are); the trackers themselves see only the rendered images.
"""

from __future__ import annotations

import cv2
import numpy as np

from app.bench.timing import median_ms
from sim.accuracy import rendered_corner_errors, rendered_edge_errors, rendered_ssd_errors
from sim.catalogue import load_catalogue
from sim.meters import feature_world
from sim.render import Renderer, mujoco_camera
from sim.world import World
from tracking.corners import Corner
from tracking.edges import EdgeGeometry, EdgeSegment, measure_edges, track_edges_in
from tracking.network import Value, construct
from tracking.ssd import SSDPattern
from tracking.window import to_grey

PAPER_EDGE_MS = 1.5  # 20 px contour, +-10 px search, 15 px mask, Sun Sparc 2
PAPER_SSD_MS = 70.0  # 20 x 20 SSD localisation
SHIFTS = 30  # sub-pixel shifts on which SSD and KLT are compared


def _median_us(fn, repeats: int, warmup: int = 5) -> float:
    return 1000 * median_ms(fn, repeats, warmup)


def _shifted(grey: np.ndarray, shift: np.ndarray) -> np.ndarray:
    """The frame moved by a sub-pixel shift, clipped to grey levels: cubic interpolation overshoots at
    the markers' black-white steps, and an overshoot cast to uint8 wraps round (-3 becomes 253),
    which would hand KLT a corrupted frame."""
    M = np.float32([[1, 0, shift[0]], [0, 1, shift[1]]])
    moved = cv2.warpAffine(grey, M, grey.shape[::-1], flags=cv2.INTER_CUBIC, borderMode=cv2.BORDER_REPLICATE)
    return np.clip(moved, 0, 255)


def _edge_windows(world: World, catalogue, cam_name: str, geometry: EdgeGeometry, n: int) -> list:
    cam = mujoco_camera(world.model, world.data, cam_name)
    wins = []
    for f in catalogue.of_kind("edge"):
        P, _ = feature_world(world, f)
        if np.any(cam.depth(P) <= 0):
            continue
        uv = cam.project(P)
        d = uv[1] - uv[0]
        for t in np.linspace(0.2, 0.8, 4):
            p = uv[0] + t * d
            w = geometry.window(p, float(np.arctan2(d[1], d[0])))
            if w.inside((cam.height, cam.width)):
                wins.append(w)
    return (wins * (n // max(len(wins), 1) + 1))[:n]


def _network(grey: np.ndarray, world: World, catalogue, cam_name: str) -> tuple[list, list, list]:
    """About a dozen basic features of the floppy insertion and the constructions of the paper's fig. 3."""
    cam = mujoco_camera(world.model, world.data, cam_name)
    edges, corners = [], []
    for label in (
        "drive.edge.side_front_left",
        "drive.edge.side_front_right",
        "drive.edge.top_front",
        "drive.slot.edge",
        "disk.edge.lead",
        "disk.edge.side_a",
        "disk.edge.side_b",
        "oru.marking.l1_edge",
    ):
        P, _ = feature_world(world, catalogue[label])
        uv = cam.project(P)
        d = uv[1] - uv[0]
        for t in (0.35, 0.65):
            e = EdgeSegment(name=label)
            if e.initialise(grey, uv[0] + t * d, float(np.arctan2(d[1], d[0]))):
                edges.append(e)
    for f in catalogue.of_kind("corner"):
        c = Corner(name=f.label)
        if len(corners) < 3 and c.initialise(grey, cam.project(feature_world(world, f)[0])[0]):
            corners.append(c)
    composites = []  # (name, construction, inputs), in order
    if len(edges) >= 2:
        composites.append(("V1", "vanishing-point", ("e0", "e1")))
        if corners:
            composites.append(("L", "towards", ("c0", "V1")))
    if len(corners) >= 2:
        composites.append(("M", "line-through", ("c0", "c1")))
    return edges, corners, composites


def _evaluate(edges: list, corners: list, composites: list) -> dict[str, Value]:
    """The composites' values from the basic features' states (up-links), as the executor's are."""
    values = {f"e{i}": Value("line", e.state.line) for i, e in enumerate(edges)}
    values.update({f"c{i}": Value("point", np.array([*c.state.point, 1.0])) for i, c in enumerate(corners)})
    for name, kind, inputs in composites:
        values[name] = construct(kind, [values[i] for i in inputs])
    return values


def bench_tracking(repeats: int = 200) -> tuple[dict, list[tuple[str, str, str]]]:
    world = World()
    world.reset("floppy")
    renderer = Renderer(world.model)
    catalogue = load_catalogue()
    grey = to_grey(renderer.render(world.data, "ext_left"))

    # Edge windows, the paper's geometry, batched and one at a time.
    paper = EdgeGeometry(length=20, search=10, mask=15)
    n = 24
    wins = _edge_windows(world, catalogue, "ext_left", paper, n)
    pol = np.ones(n)
    batch_us = _median_us(lambda: measure_edges(grey, paper, wins, pol), repeats) / n
    single_us = _median_us(lambda: measure_edges(grey, paper, wins[:1], pol[:1]), repeats)
    ssd = _ssd_against_klt(world, catalogue, grey, repeats)
    network = _stereo_network(world, renderer, catalogue, repeats)
    accuracy = _accuracy(world, renderer, catalogue)
    renderer.close()
    result = {
        "edge_window_us": batch_us,
        "edge_window_single_call_us": single_us,
        **{k: v for k, v in {**ssd, **network, **accuracy}.items() if not k.startswith("_")},
    }
    return result, _rows(result, ssd, network, accuracy)


def _ssd_against_klt(world: World, catalogue, grey: np.ndarray, repeats: int) -> dict:
    """SSD against KLT on the same patch and the same sub-pixel shifts of the rendered frame: timed on
    one shift, their errors compared over many (at one shift either can be the luckier)."""
    centre = mujoco_camera(world.model, world.data, "ext_left").project(feature_world(world, catalogue.target(2))[0])[0]
    s = SSDPattern(size=20, warp="translation", levels=1)
    if not s.initialise(grey, centre):
        raise RuntimeError("the SSD pattern would not initialise on target 2")
    g8 = np.rint(grey).astype(np.uint8)
    pts = centre[None].astype(np.float32)

    def ssd_once(moved: np.ndarray) -> np.ndarray:
        s.matrix[:2, 2] = centre
        s.state = s.state.__class__(centre.copy(), s.matrix.copy(), 0.0, 0)
        return s.track(moved).centre

    def klt_once(moved8: np.ndarray) -> np.ndarray:
        return cv2.calcOpticalFlowPyrLK(g8, moved8, pts, None, winSize=(21, 21), maxLevel=0)[0][0]

    shifts = np.random.default_rng(0).uniform(-2.0, 2.0, (SHIFTS, 2))
    shifts[0] = (1.3, -0.7)
    moved = [_shifted(grey, shift) for shift in shifts]
    moved8 = [np.rint(m).astype(np.uint8) for m in moved]
    shift_ssd = [float(np.linalg.norm(ssd_once(m) - (centre + d))) for m, d in zip(moved, shifts, strict=True)]
    shift_klt = [float(np.linalg.norm(klt_once(m) - (centre + d))) for m, d in zip(moved8, shifts, strict=True)]
    return {
        "ssd_20x20_us": _median_us(lambda: ssd_once(moved[0]), repeats),
        "klt_20x20_us": _median_us(lambda: klt_once(moved8[0]), repeats),
        "ssd_shift_median_px": float(np.median(shift_ssd)),
        "klt_shift_median_px": float(np.median(shift_klt)),
        "_ssd_worst_px": max(shift_ssd),
        "_klt_worst_px": max(shift_klt),
    }


def _stereo_network(world: World, renderer: Renderer, catalogue, repeats: int) -> dict:
    """The floppy insertion's network in both images, batched, beside each edge window in a call of its own."""
    nets = []
    images = {}
    for cam_name in ("ext_left", "ext_right"):
        images[cam_name] = to_grey(renderer.render(world.data, cam_name))
        nets.append(_network(images[cam_name], world, catalogue, cam_name))

    windows = [edges + [e for c in corners for e in c.windows()] for edges, corners, _ in nets]

    def composites():
        for edges, corners, net in nets:
            for c in corners:
                c.edges_tracked()
            _evaluate(edges, corners, net)

    def network_once():
        # both images' windows in one batch per geometry, then each image's composites
        track_edges_in([(images[cam_name], w) for w, cam_name in zip(windows, images, strict=True)])
        composites()

    def network_one_by_one():
        # the peer: the same features, each edge window measured in a call of its own
        for w, cam_name in zip(windows, images, strict=True):
            for e in w:
                e.track(images[cam_name])
        composites()

    return {
        "stereo_network_ms": _median_us(network_once, max(20, repeats // 4)) / 1000,
        "stereo_network_one_by_one_ms": _median_us(network_one_by_one, max(20, repeats // 4)) / 1000,
        "_basics": [len(e) + len(c) for e, c, _ in nets],
    }


def _accuracy(world: World, renderer: Renderer, catalogue) -> dict:
    """Accuracy on rendered images against the true projections."""
    edge_rows = [
        r[4]
        for r in rendered_edge_errors(world, renderer, catalogue, EdgeGeometry(length=40))
        if not isinstance(r[4], str)
    ]
    edge_pos, edge_ang = np.array(edge_rows).T
    corner_errs = np.array(
        [r[3] for r in rendered_corner_errors(world, renderer, catalogue) if not isinstance(r[3], str)]
    )
    ssd_errs, _ = rendered_ssd_errors(world, renderer, catalogue)
    return {
        "edge_rms_px": float(np.sqrt(np.mean(edge_pos**2))),
        "edge_angle_rms_deg": float(np.sqrt(np.mean(edge_ang**2))),
        "corner_rms_px": float(np.sqrt(np.mean(corner_errs**2))),
        "ssd_rms_px": float(np.sqrt(np.mean(np.square(ssd_errs)))),
        "_edges": len(edge_pos),
        "_corners": len(corner_errs),
    }


def _rows(result: dict, ssd: dict, network: dict, accuracy: dict) -> list[tuple[str, str, str]]:
    batch_us, single_us = result["edge_window_us"], result["edge_window_single_call_us"]
    ssd_us, klt_us = ssd["ssd_20x20_us"], ssd["klt_20x20_us"]
    network_ms, one_by_one_ms = network["stereo_network_ms"], network["stereo_network_one_by_one_ms"]
    basics = network["_basics"]
    return [
        (
            "edge window (20 px, +-10, mask 15)",
            f"{batch_us:.1f} us",
            f"paper {PAPER_EDGE_MS * 1000:.0f} us: {PAPER_EDGE_MS * 1000 / batch_us:.0f}x; "
            f"one window per call {single_us:.0f} us",
        ),
        (
            "SSD 20 x 20, 1.3 px shift",
            f"{ssd_us:.1f} us",
            f"paper {PAPER_SSD_MS:.0f} ms: {PAPER_SSD_MS * 1000 / ssd_us:.0f}x; "
            f"peer KLT {klt_us:.1f} us ({klt_us / ssd_us:.2f}x)",
        ),
        (
            f"SSD vs KLT error, {SHIFTS} shifts of up to 2 px",
            f"{ssd['ssd_shift_median_px']:.3f} px",
            f"median; worst {ssd['_ssd_worst_px']:.3f} px; "
            f"KLT median {ssd['klt_shift_median_px']:.3f}, worst {ssd['_klt_worst_px']:.3f} px",
        ),
        (
            "stereo network, floppy insertion",
            f"{network_ms:.2f} ms",
            f"{basics[0]} + {basics[1]} basic features, with vanishing point and lines; goal 1 ms; "
            f"one edge window per call {one_by_one_ms:.2f} ms ({one_by_one_ms / network_ms:.1f}x)",
        ),
        (
            "edge accuracy (40-row windows)",
            f"{result['edge_rms_px']:.3f} px RMS",
            f"angle {result['edge_angle_rms_deg']:.3f} deg RMS over {accuracy['_edges']} windows; goal 0.1 px, 0.1 deg",
        ),
        ("corner accuracy", f"{result['corner_rms_px']:.3f} px RMS", f"{accuracy['_corners']} corners; goal 0.15 px"),
        ("SSD accuracy, panning camera", f"{result['ssd_rms_px']:.3f} px RMS", "goal 0.1 px"),
    ]
