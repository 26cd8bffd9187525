"""XVision-style tracking on images only: windows, basic features, feature networks, correspondence.

It sees images and numbers only: it imports nothing of ``sim``, ``servo`` or ``app``.
"""

import cv2

# The tracker's OpenCV calls work on small regions (a marker's crop, its sides' profiles): handing
# each to a thread pool costs more than it saves, and on two cores the pool's threads contend with
# rendering and physics. Measured side by side: a tracked marker 0.94 ms median with one thread
# against 1.02 ms with two; a whole-frame marker detection is no slower (16 ms either way).
cv2.setNumThreads(1)

_warm = False


def warm_up() -> None:
    """Compile the tracker's kernels now (or load them from the cache beside their modules), once a
    process: compiling them at first use takes about 5 s, which a control loop must not spend in
    one of its cycles. Loading them from the cache takes about 0.3 s."""
    global _warm
    if _warm:
        return
    import numpy as np

    from tracking import edges, targets

    grey = np.zeros((40, 40), np.float32)
    geometry = edges.EdgeGeometry()
    # the window sampler and the edge measurement, both
    edges.measure_edges(grey, geometry, [geometry.window(np.array([20.0, 20.0]), 0.0)], np.ones(1))
    targets._fit_lines(np.random.default_rng(0).normal(size=(4, 8, 2)))
    targets._gradient_centroids(np.zeros((4, 8), np.float32), -0.7, 0.2, 1.5)
    _warm = True
