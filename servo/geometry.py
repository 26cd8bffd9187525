"""Projective geometry of the stereo rig (paper section 2.1), from the believed calibration only.

Cameras are ``servo.camera.PinholeCamera`` objects (pure numpy: K, the world-from-camera rotation R
and the centre c). Image points are pixels; image lines are homogeneous 3-vectors with (a, b) of
unit norm, so l . (u, v, 1) is a signed distance in pixels.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from servo.camera import PinholeCamera


def g(cam: PinholeCamera, P: np.ndarray) -> np.ndarray:
    """Eq. (2): the pixel (u, v) of world point P."""
    return cam.project(np.asarray(P, float)[None])[0]


def dg_dP(cam: PinholeCamera, P: np.ndarray) -> np.ndarray:
    """2 x 3 Jacobian of g with respect to the world point."""
    x, y, z = (np.asarray(P, float) - cam.c) @ cam.R
    fx, fy = cam.intrinsics.fx, cam.intrinsics.fy
    # pixel = (fx x/z + cx, fy y/z + cy); d(x/z, y/z)/dPc, then dPc/dP = Sigma = R^T
    dn = np.array([[fx / z, 0.0, -fx * x / z**2], [0.0, fy / z, -fy * y / z**2]])
    return dn @ cam.R.T


def h(cam: PinholeCamera, L_point: np.ndarray, L_dir: np.ndarray) -> np.ndarray:
    """Eq. (3): the normalised homogeneous image line of the world line (point, direction)."""
    return cam.project_line(L_point, L_dir)


def point_velocity_map(P: np.ndarray, origin: np.ndarray) -> np.ndarray:
    """3 x 6 map from a twist (v at ``origin``, omega; world axes) to the velocity of the rigid point P."""
    x, y, z = np.asarray(P, float) - origin
    return np.array([[1.0, 0, 0, 0, z, -y], [0, 1.0, 0, -z, 0, x], [0, 0, 1.0, y, -x, 0]])


def triangulate(
    c1: PinholeCamera, c2: PinholeCamera, p1: np.ndarray, p2: np.ndarray, P: tuple[np.ndarray, np.ndarray] | None = None
) -> np.ndarray:
    """Linear (DLT) triangulation of one point seen at p1 and p2 (projection matrices may be given).

    The four DLT equations in (X, Y, Z, 1) solved by least squares: the same point as the SVD
    solution for consistent pixels, and a 3 x 3 solve instead of a 4 x 4 SVD.
    """
    P1, P2 = P if P is not None else (c1.projection_matrix, c2.projection_matrix)
    A = np.array([p1[0] * P1[2] - P1[0], p1[1] * P1[2] - P1[1], p2[0] * P2[2] - P2[0], p2[1] * P2[2] - P2[1]])
    A3 = A[:, :3]
    return np.linalg.solve(A3.T @ A3, -A3.T @ A[:, 3])


def back_projected_plane(cam: PinholeCamera, l: np.ndarray) -> np.ndarray:
    """The world plane (4-vector) through the camera centre that projects onto image line l."""
    return cam.projection_matrix.T @ np.asarray(l, float)


def triangulate_line(
    c1: PinholeCamera, c2: PinholeCamera, l1: np.ndarray, l2: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The world line (point nearest the rig's midpoint, unit direction) seen as l1 and l2.

    It is the meet of the two back-projected planes; near-parallel planes (a line through both
    centres, i.e. along the baseline) make it ill determined, which ``line_conditioning`` reports.
    """
    a, b = back_projected_plane(c1, l1), back_projected_plane(c2, l2)
    d = np.cross(a[:3], b[:3])
    n = np.linalg.norm(d)
    if n < 1e-9 * np.linalg.norm(a[:3]) * np.linalg.norm(b[:3]):
        raise ValueError("the two image lines back-project to the same plane: the line lies along the baseline")
    d /= n
    # the point on both planes nearest the midpoint of the camera centres
    m = (c1.c + c2.c) / 2
    A = np.vstack([a[:3], b[:3], d])
    rhs = np.array([-a[3], -b[3], d @ m])
    return np.linalg.solve(A, rhs), d


def line_conditioning(c1: PinholeCamera, c2: PinholeCamera, l1: np.ndarray, l2: np.ndarray) -> float:
    """Sine of the angle between the two back-projected planes (0: the line's depth is unobservable)."""
    a, b = back_projected_plane(c1, l1)[:3], back_projected_plane(c2, l2)[:3]
    return float(np.linalg.norm(np.cross(a, b)) / (np.linalg.norm(a) * np.linalg.norm(b)))


def E_matrix(c1: PinholeCamera, c2: PinholeCamera, P: np.ndarray) -> np.ndarray:
    """3 x 4 E: keeps the three independent observations of a point in a stereo pair.

    Four image coordinates see a three-dimensional point, so one combination is redundant (it
    measures the epipolar constraint, which a point always satisfies). E is an orthonormal basis of
    the 3-D space the stacked image Jacobian spans: E (p - q) is in pixels, and the component it
    drops is the one along which a point cannot move.
    """
    J4 = np.vstack([dg_dP(c1, P), dg_dP(c2, P)])
    U, _, _ = np.linalg.svd(J4, full_matrices=False)
    return U.T


# A line within this of the epipolar lines crosses them too obliquely for a match along it to mean much.
MIN_EPIPOLAR_ANGLE_DEG = 3.0


def stand_off(
    c1: PinholeCamera,
    c2: PinholeCamera,
    F: np.ndarray,
    l: tuple[np.ndarray, np.ndarray],
    x: tuple[np.ndarray, np.ndarray],
    height_m: float,
    up: tuple[float, float, float] = (0.0, 0.0, 1.0),
) -> tuple[np.ndarray, np.ndarray] | str:
    """Images (u, v) in both cameras of the point a height up the world line seen as ``l`` from its
    point seen at ``x``; or why there is none.

    The believed rig says where along the first image's line that height falls (its only use: the
    height is as good as the calibration). The point is then put on that line exactly, and its match in
    the second image is where the line crosses the point's epipolar line, from ``F`` (first camera to
    second, the targets'): the two images are of one point of the line in space, whatever the
    calibration's error.

    F's own error is taken out where it is known: ``x`` is seen in both images, so its distance from
    its epipolar line is F's error there, and the match is put at that distance from the point's own
    epipolar line, a few pixels away. Left in (0.08 and 0.22 px at the floppy slot's two ends on one
    bench seed), it matched the two images' stand-off points at different heights, differently at the
    two ends, and the line through them (the floppy's M) left the plane of L and L2: with every feature
    at its true image the disk ended 0.17-0.19 degrees turned about L, 0.01-0.04 with it taken out
    (bench seeds 2 and 5)."""
    l1, l2 = (np.asarray(v, float) / np.hypot(v[0], v[1]) for v in l)
    try:
        X, d = triangulate_line(c1, c2, l1, l2)
    except ValueError as e:
        return str(e)
    del X
    if d @ np.asarray(up, float) < 0:  # "up" the line: away from the floor
        d = -d
    P = triangulate(c1, c2, np.asarray(x[0], float), np.asarray(x[1], float))
    # the image step the height makes, added to where the point is seen (the believed rig's reprojection
    # of its own triangulation misses by its error; its step over a few millimetres does not)
    step = c1.project(np.array([P + height_m * d, P]))
    t = np.asarray(x[0], float) + step[0] - step[1]
    p1 = t - (l1[:2] @ t + l1[2]) * l1[:2]  # the foot on the first image's line
    e2 = F @ np.array([p1[0], p1[1], 1.0])
    e2 = e2 / np.hypot(e2[0], e2[1])
    ex = F @ np.array([*np.asarray(x[0], float)[:2], 1.0])
    ex = ex / np.hypot(ex[0], ex[1])
    if ex[:2] @ e2[:2] < 0:
        ex = -ex
    e2 = e2 - [0.0, 0.0, float(ex @ [*np.asarray(x[1], float)[:2], 1.0])]  # F's error at x, carried over
    if abs(l2[0] * e2[1] - l2[1] * e2[0]) < np.sin(np.radians(MIN_EPIPOLAR_ANGLE_DEG)):
        return "the line runs along the epipolar lines: its points have no single match in the other image"
    m = np.cross(l2, e2)
    return p1, m[:2] / m[2]


def pose_onto_lines(
    start: tuple[np.ndarray, np.ndarray], local: np.ndarray, lines: list[tuple[np.ndarray, np.ndarray]]
) -> tuple[np.ndarray, np.ndarray]:
    """The pose (position, rotation) of a body that puts its points ``local`` (n, 3, in its frame) each
    on its line (point, unit direction), nearest ``start``: Gauss-Newton on the points' distances."""
    pos, R = np.asarray(start[0], float).copy(), np.asarray(start[1], float).copy()
    for _ in range(50):
        res, jac = [], []
        for X_local, (lp, lv) in zip(local, lines, strict=True):
            r = R @ X_local
            perp = np.eye(3) - np.outer(lv, lv)
            res.append(perp @ (pos + r - lp))
            jac.append(perp @ np.hstack([np.eye(3), -pin.skew(r)]))
        dx = -np.linalg.lstsq(np.vstack(jac), np.concatenate(res), rcond=None)[0]
        pos = pos + dx[:3]
        R = pin.exp3(dx[3:]) @ R
        if np.linalg.norm(dx) < 1e-12:
            break
    return pos, R
