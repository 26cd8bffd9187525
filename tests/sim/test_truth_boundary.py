"""Truth stays in the simulator: what a controller can reach is images, encoders, sensors, commands and
the believed calibration. Three guards: servo/ and tracking/ import nothing of sim/ or app/ (the folders
show the boundary); only the listed wiring and meters in sim/ and app/ import the truth; and the
controller's handle on a site exposes none of it."""

import ast
import warnings
from pathlib import Path

import numpy as np

from servo.calibration import Calibration
from sim.calibration import CalibrationError, true_calibration
from sim.mj import mujoco
from sim.render import Renderer
from sim.site import SiteIO
from sim.world import World
from sim.world_error import WorldError, WorldErrorMagnitudes

ROOT = Path(__file__).resolve().parents[2]
TRUTH_MODULES = {"sim.world", "sim.world_error", "sim.meters", "sim.render", "sim.mj", "mujoco"}
TRUTH_NAMES = {"true_calibration", "mujoco_camera", "feature_world"}
# Physics, rendering, error meters, and the wiring that builds a site; nothing that decides motion.
MAY_TOUCH_TRUTH = {
    "sim/world.py",
    "sim/world_error.py",
    "sim/meters.py",
    "sim/accuracy.py",
    "sim/experiment.py",
    "sim/hand_experiment.py",
    "sim/grasp_experiment.py",
    "sim/render.py",
    "sim/mj.py",
    "sim/site.py",
    "sim/linked.py",
    "sim/remote_process.py",
    "sim/local.py",  # builds the ground's own nominal world, which knows nothing of the remote's truth
    "sim/assets.py",
    "sim/kinematics.py",
    "sim/calibration.py",
    "app/cli.py",
    "app/serve.py",
    "app/scene.py",
    "app/camera_check.py",
    "app/bench/rendering.py",
    "app/bench/tracking.py",
    "app/bench/servo.py",
    "app/bench/link.py",
    "app/bench/session.py",
    "app/session/truth.py",  # a scripted session's true world and the meters of its report
    "app/campaign/spec.py",  # parses a sweep's world errors (the magnitudes the true world is built with)
    "app/campaign/runs.py",  # sets a run's true world errors, as a bench does; its meters are the experiments'
}


def imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            found.add(node.module)
            found |= {f"{node.module}.{a.name}" for a in node.names}
            found |= {a.name for a in node.names}
    return found


def python_files(*packages):
    for p in packages:
        yield from sorted((ROOT / p).rglob("*.py"))


def test_tracking_and_servo_see_no_simulator():
    # servo may use the pinhole geometry of servo.camera (pure numpy); tracking sees images only
    allowed = {"tracking": set(), "servo": {"servo.camera"}}
    for package, ok in allowed.items():
        for f in python_files(package):
            bad = {
                n
                for n in imports(f)
                if n.split(".")[0] in ("sim", "app", "mujoco") and not any(n.startswith(a) for a in ok)
            }
            assert not bad, f"{f.relative_to(ROOT)} imports {bad}"


def test_only_physics_rendering_meters_and_wiring_import_the_truth():
    for f in python_files("sim", "app", "servo", "tracking"):
        rel = str(f.relative_to(ROOT))
        touched = (imports(f) & TRUTH_MODULES) | (imports(f) & TRUTH_NAMES)
        if touched:
            assert rel in MAY_TOUCH_TRUTH, f"{rel} reaches the truth through {sorted(touched)}"


def reachable(obj, seen=None, depth=0):
    """Everything reachable from obj's public attributes (no leading underscore)."""
    seen = set() if seen is None else seen
    if id(obj) in seen or depth > 6:
        return
    seen.add(id(obj))
    yield obj
    if isinstance(obj, (str, bytes, int, float, bool, np.ndarray, type(None))):
        return
    if isinstance(obj, dict):
        children = list(obj.values())
    elif isinstance(obj, (list, tuple, set)):
        children = list(obj)
    else:
        names = [n for n in dir(obj) if not n.startswith("_")]
        children = []
        for n in names:
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    v = getattr(obj, n)
            except Exception:
                continue
            if callable(v) and not isinstance(v, (Calibration,)):
                continue
            children.append(v)
    for c in children:
        yield from reachable(c, seen, depth + 1)


def test_the_site_handle_exposes_no_truth():
    err = WorldError.sample(1, WorldErrorMagnitudes(object_mm=10, object_deg=3))
    world = World(error=err)
    truth = true_calibration(world.model)
    believed = CalibrationError.sample(1).believed(truth)
    site = SiteIO(world, Renderer(world.model), believed)
    for obj in reachable(site):
        assert not isinstance(obj, (World, mujoco.MjModel, mujoco.MjData, Renderer, WorldError)), type(obj)
        assert obj is not truth and obj is not truth.kinematics
    # and what it does expose is the believed calibration, not a copy of the truth
    q = site.encoders()
    assert not np.allclose(site.believed.camera("ext_left", q).c, truth.camera("ext_left", q).c)
    frames = site.capture(("ext_left",))
    assert frames["ext_left"].image.shape == (480, 640, 3)
