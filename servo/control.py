"""The control law, shared control, and the mapping from twist to joints (paper section 2.1).

u = -J+ (k1 e + k2 integral(e)), J+ = J^T (J J^T)^-1 (the paper's non-square formula is a typo), with
anti-windup and velocity saturation; operator commands enter through the null space of J, so they
move only the degrees of freedom the task leaves free.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


def pinv_rows(J: np.ndarray, damping: float = 0.0, weights: np.ndarray | None = None) -> np.ndarray:
    """J+ = W J^T (J W J^T + damping^2 I)^-1 for a wide or square J of full row rank.

    With weights W (diagonal, per column) it is the solution of least W^-1-weighted norm. A tall J
    (more constraints than directions: four points of an approach, points and lines together) has
    no right inverse: J J^T is singular, and inverting it anyway gave a twist of noise. Its J+ is
    the least-squares one, unique when J has full column rank (so the weights do not enter).
    """
    if J.shape[0] > J.shape[1]:
        return np.linalg.pinv(J, rcond=1e-10)
    JW = J.T if weights is None else weights[:, None] * J.T
    return JW @ np.linalg.inv(J @ JW + damping**2 * np.eye(J.shape[0]))


def saturate(twist: np.ndarray, max_linear: float, max_angular: float) -> tuple[np.ndarray, bool]:
    """Scale a twist down (direction kept) so neither its linear nor its angular speed exceeds a limit."""
    k = max(np.linalg.norm(twist[:3]) / max_linear, np.linalg.norm(twist[3:]) / max_angular, 1.0)
    return twist / k, k > 1.0


@dataclass
class PIRegulator:
    """The paper's proportional-integral law on an image error, in units of pixels per second."""

    k1: float = 2.0  # 1/s
    k2: float = 0.1  # 1/s^2
    max_linear: float = 0.05  # m/s
    max_angular: float = 0.35  # rad/s
    integral_limit: float = 20.0  # px s, per component
    integral_zone_px: float = 1.0  # integrate only this close to the goal: far away, P alone is right
    # A twist's least-norm solution weighs 1 rad/s like 1 m/s, so it would turn the hand to sweep a
    # point across an image rather than move it; rotations cost as if at this lever arm instead.
    rotation_length_m: float = 0.3
    integral: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def reset(self) -> None:
        self.integral = np.zeros(0)

    def __call__(
        self,
        e: np.ndarray,
        J: np.ndarray,
        dt: float,
        operator: np.ndarray | None = None,
        max_step_px: float | None = None,
    ) -> np.ndarray:
        """The twist for error ``e`` with Jacobian ``J``. ``max_step_px`` bounds the image motion one
        cycle of it predicts (J u dt, per component) to what the trackers can follow: a slow rate, a
        large error or a badly calibrated Jacobian then slows the approach instead of losing a feature."""
        if self.integral.shape != e.shape:
            self.integral = np.zeros_like(e)
        w = np.array([1.0, 1.0, 1.0, *([self.rotation_length_m**-2] * 3)])
        Jp = pinv_rows(J, weights=w)
        u = -Jp @ (self.k1 * e + self.k2 * self.integral)
        bounded = False
        if max_step_px is not None:
            step = float(np.max(np.abs(J @ u))) * dt
            if step > max_step_px:
                u *= max_step_px / step
                bounded = True
        if operator is not None:
            u = u + (np.eye(J.shape[1]) - Jp @ J) @ operator
        u, saturated = saturate(u, self.max_linear, self.max_angular)
        saturated = saturated or bounded
        # anti-windup: integrate only near the goal, while the output is not saturated, and never past
        # the limit (an integral wound up on the way in overshoots the goal and unwinds slowly)
        if not saturated and np.max(np.abs(e)) < self.integral_zone_px:
            self.integral = np.clip(self.integral + e * dt, -self.integral_limit, self.integral_limit)
        return u


def twist_to_joints(
    J_arm: np.ndarray,
    twist: np.ndarray,
    q: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    damping: float = 0.01,
    margin: float = np.radians(3.0),
) -> np.ndarray:
    """Joint velocities for a twist by damped least squares, with joints at their limits held.

    A joint within ``margin`` of a limit and asked to go further is removed and the rest re-solved
    (the world reports a joint stopped at its limit; nothing here needs to).
    """
    active = np.ones(J_arm.shape[1], bool)
    for _ in range(J_arm.shape[1]):
        Ja = J_arm[:, active]
        qd = np.zeros(J_arm.shape[1])
        qd[active] = Ja.T @ np.linalg.solve(Ja @ Ja.T + damping**2 * np.eye(6), twist)
        blocked = [
            i
            for i in np.flatnonzero(active)
            if (q[i] < lower[i] + margin and qd[i] < 0) or (q[i] > upper[i] - margin and qd[i] > 0)
        ]
        if not blocked:
            return qd
        active[blocked] = False
    return np.zeros(J_arm.shape[1])


@dataclass
class Monitor:
    """Convergence, divergence, stall and timeout of a servo, judged on the image error (pixels).

    With ``mean_tolerance_px`` it converges when every component of every sample in the settle window
    is under ``tolerance_px`` and the window's mean of each component is under ``mean_tolerance_px``:
    edge meets jitter from frame to frame (0.1 px, several tenths beside a parallel edge), and the pose
    follows the mean, not the worst sample. Stall is then judged on that mean too.
    """

    tolerance_px: float = 0.3
    settle_cycles: int = 10
    timeout_s: float = 30.0
    stall_s: float = 4.0
    divergence_factor: float = 3.0
    mean_tolerance_px: float | None = None
    _window: list[np.ndarray] = field(default_factory=list)
    _initial: float | None = None
    _best: float = np.inf
    _best_t: float = 0.0

    def update(self, e: np.ndarray, t: float, measured: bool = True) -> str | None:
        """None while running; else 'converged' or a sentence naming the failure.

        ``measured=False``: some feature was predicted this cycle, not seen, so the cycle cannot
        count towards convergence (only the timeout still runs).
        """
        e = np.asarray(e, float)
        err = float(np.max(np.abs(e))) if len(e) else 0.0
        if self._initial is None:
            self._initial, self._best, self._best_t = err, err, t
        if not measured:
            self._window.clear()
            return f"timed out after {self.timeout_s:.0f} s" if t > self.timeout_s else None
        if self._window and self._window[-1].shape != e.shape:
            self._window.clear()  # the task changed its error (a phase of a composite operation)
        self._window = [*self._window[-(self.settle_cycles - 1) :], e] if self.settle_cycles > 1 else [e]
        level = err
        if self.mean_tolerance_px is not None:
            level = float(np.max(np.abs(np.mean(self._window, axis=0)))) if len(e) else 0.0
        full = len(self._window) >= self.settle_cycles
        quiet = full and all(float(np.max(np.abs(w), initial=0.0)) < self.tolerance_px for w in self._window)
        if quiet and (self.mean_tolerance_px is None or level < self.mean_tolerance_px):
            return "converged"
        if err > self.divergence_factor * max(self._initial, self.tolerance_px * 10):
            return f"diverged: the image error grew from {self._initial:.1f} px to {err:.1f} px"
        if level < 0.99 * self._best:
            self._best, self._best_t = level, t
        elif t - self._best_t > self.stall_s:
            what = "" if self.mean_tolerance_px is None else f"'s mean over {self.settle_cycles} cycles"
            return f"stalled: the image error{what} stayed at {level:.2f} px for {self.stall_s:.0f} s"
        if t > self.timeout_s:
            return f"timed out after {self.timeout_s:.0f} s with {err:.2f} px of image error left"
        return None
