"""Where the workcell files live, installed or in a checkout (assets/ sits beside sim/ in both)."""

from pathlib import Path

from sim.mj import mujoco

ASSETS_DIR = Path(__file__).resolve().parent.parent / "assets"
WORKCELL_XML = ASSETS_DIR / "workcell.xml"
FEATURES_TOML = ASSETS_DIR / "features.toml"


def load_model() -> mujoco.MjModel:
    """Compile the nominal workcell: the model the ground station believes in."""
    return mujoco.MjModel.from_xml_path(str(WORKCELL_XML))
