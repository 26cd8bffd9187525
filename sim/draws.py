"""Random draws of errors with an exact size: a sign, or a direction, from a seeded generator.

Calibration and world errors both state a magnitude and draw only where it points, so a sweep over
magnitudes is a sweep over one number.
"""

import numpy as np


def random_sign(rng: np.random.Generator) -> float:
    return 1.0 if rng.random() < 0.5 else -1.0


def random_unit(rng: np.random.Generator, n: int) -> np.ndarray:
    v = rng.normal(size=n)
    return v / np.linalg.norm(v)
