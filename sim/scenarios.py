"""Named start states of the workcell.

Arm joints come from the MJCF keyframe of the same name; what a keyframe cannot say (which weld holds
the disk) is said here.
"""

from dataclasses import dataclass
from typing import Literal

DiskHolder = Literal["gripper", "rack"]


@dataclass(frozen=True)
class Scenario:
    name: str
    disk_holder: DiskHolder
    description: str


SCENARIOS: dict[str, Scenario] = {
    s.name: s
    for s in (
        Scenario("home", "rack", "arm parked above the workspace, disk stowed in its rack"),
        Scenario(
            "floppy",
            "gripper",
            "disk in the gripper about 15 cm and 12 degrees from the drive slot, drive in view of the external cameras",
        ),
        Scenario(
            "oru",
            "rack",
            "open gripper above the ORU handle, the markings l1 and l2 in view of the palm cameras",
        ),
    )
}


def scenario(name: str) -> Scenario:
    try:
        return SCENARIOS[name]
    except KeyError:
        raise ValueError(f"unknown scenario {name!r}; known: {', '.join(SCENARIOS)}") from None
