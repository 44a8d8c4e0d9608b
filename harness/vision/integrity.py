"""Integrity of visual fixes: which fixes may reach the filter, and how far the filter can be trusted.

A matcher's acceptance (peak height, peak ratio, curvature) judges one correlation surface alone. On
real imagery of another date a surface can have a clear, wrong peak, so a fix must also agree with
its neighbours in time before the filter sees it:

*Fix-to-fix consistency* (:class:`FixCorroborator`): the displacement between two fixes must match
the inertial displacement over the same interval. With fixes ``z_i``, ``z_j`` (north, east, m) at
capture times ``t_i > t_j``, ``D`` the trapezoidal integral of the filter's velocity estimates
sampled at every frame in between (:meth:`FixCorroborator.observe`), ``P_v`` the mean of the
horizontal velocity covariances at ``t_i`` and ``t_j``::

    d = (z_i - z_j) - D(t_j, t_i)
    S = R_i + R_j - c rho (L_i L_j^T + L_j L_i^T) + P_v (t_i - t_j)^2 + (sum_k sigma_a dt_k^2 / 2)^2 I

(``L`` the Cholesky factors of the fix covariances, ``c`` the share of them that is correlated
between frames with ``rho = exp(-dt / tau)``, as the filter models it; ``sigma_a`` an acceleration
allowance for the trapezoid rule, summed over the sampling steps ``dt_k``), and
``d^T S^-1 d <= chi2_2(0.99) = 9.210``. A fix is *corroborated* when some fix the matcher accepted
in the last ``window_s`` seconds is consistent with it; only corroborated fixes are passed to the
filter, whose own gate (innovation against the predicted covariance) and re-acquisition rule
(several mutually consistent fixes in a row, never one) come next. The filter's estimate itself is
deliberately not used here: it moves when fixes are applied, the velocity barely does.

*Independent views when the filter cannot judge* (``min_separation_m``): two frames that see the
same ground make the same matching error, a wrong peak included; on a hovering or slow vehicle, two
consecutive wrong fixes agree with each other and with the inertial motion (measured on the
replayed quadcopter log: pairs 0.5 and 1 s apart, 4 m and 41 m wrong, each pair within 0.8 m of
each other). While the filter is tight that does no harm, since its own gate rejects a peak far
from the prediction. But when its 99 % gate is wider than the matcher's exclusion radius, a wrong
peak that beat every competitor of the search window also passes the gate, and its small
covariance captures the filter. The caller then asks for ``min_separation_m`` (half a footprint):
only a held fix at least that far from the new one on the ground, that is a view of mostly other
ground, may corroborate it, looked for over the last ``capture_window_s``. It may also ask the fix's
own peak to stand out (``min_peak_ratio``, the scenario's ``pipelines.capture_peak_ratio``), since no
one else can judge it: over the matcher-accepted fixes of the real cross-date scenarios (3,232 fixes,
every pipeline, session 6), the share more than 3 grid px off was 23 % at peak ratios 1.2-1.3, 16 %
at 1.3-1.5, 3.8 % at 1.5-2, 1.2 % at 2-3 and 0.6 % above 3.

*Solution separation* (:class:`SolutionSeparation`): a fix must also agree with the solution
of the same sensors without vision (INS + barometer + GNSS, run alongside), the way RAIM's solution
separation compares the full-set and the subset solutions. With ``p_0`` and ``P_0`` that solution's
horizontal position and covariance at the fix's capture time (its real-time output, so only what had
arrived by then), ``z`` and ``R`` the fix and its covariance and ``V`` what else moves a fix off the
true position (map registration, the ground motion of the attitude error the fix was computed
with)::

    d = z - p_0,   d^T (P_0 + R + V)^-1 d <= chi2_2(SEPARATION_PROBABILITY) = 13.82

The vision-free solution never sees a fix, so no run of wrong fixes can move the bound; its
covariance grows with the outage, so the test rejects only what is wrong beyond doubt. It applies
only while the receiver delivers no position (an outage, or a jammer that broke its lock): the
vision-free solution is then an INS coasting from its last GNSS fix. While positions arrive the
test is off, since a spoofed receiver would drag the reference with it and the separation would
then refuse the very fixes that contradict the spoofer (measured on spoofing-drag: RMS 2.10 m
became 104 m with the test always on); the filter's own gate, tight while GNSS is in use, judges
fixes then. It is the guard against capture: measured on the Ucayali scenario over 8 seeds
(session 8), the Sobel pipeline's fixes it rejected were 91 % more than 3 grid px off (median
469 m), and on one seed the end of the outage went from 433 m off to 189 m (INS + GNSS: 55 m). It
cannot help where a wrong fix lies inside the vision-free bound: on the Alaska scenario it rejected
nothing.

*Integrity figures* of a navigation run against the truth (:func:`protection_levels_m`): the 99 %
horizontal protection level ``HPL = 3.035 sqrt(lambda_max(P_h))`` (3.035 = sqrt(chi2_2(0.99))); an
epoch is *misleading* when the true horizontal error exceeds it.

*Wrong fixes* are counted in pixels of the matching grid (:data:`WRONG_FIX_PX`), so the threshold
means the same on a 0.1 m orthophoto and on a 10 m satellite tile.

Frames: positions and covariances here are local north/east (m), as the filter uses them.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from harness.probability import chi2_quantile

__all__ = [
    "CHI2_2_95",
    "CHI2_2_99",
    "HPL_99_FACTOR",
    "WRONG_FIX_PX",
    "SEPARATION_PROBABILITY",
    "CorroborationConfig",
    "FixCorroborator",
    "SolutionSeparation",
    "protection_levels_m",
    "mahalanobis2",
    "attitude_offset_ne_m",
]

CHI2_2_95 = chi2_quantile(0.95, 2)  # 5.991: the 95 % ellipse of a 2-D Gaussian
CHI2_2_99 = chi2_quantile(0.99, 2)  # 9.210
HPL_99_FACTOR = math.sqrt(CHI2_2_99)  # 3.035
WRONG_FIX_PX = 3.0  # a used fix further than this many matching-grid pixels from the truth is wrong
SEPARATION_PROBABILITY = 0.999  # chi-square gate of a fix against the vision-free solution (13.82, 2 dof)


def mahalanobis2(error: np.ndarray, cov: np.ndarray) -> float:
    """Squared Mahalanobis length ``e^T C^-1 e`` of a 2-D error with covariance ``cov``."""
    return float(error @ np.linalg.solve(cov, error))


def attitude_offset_ne_m(
    rays_body: np.ndarray,
    c_nb_true: np.ndarray,
    height_true_m: float,
    c_nb_used: np.ndarray,
    height_used_m: float,
) -> np.ndarray:
    """Where a PERFECT matcher's fix lies relative to the true position (north, east, m), because the
    fix was computed with the estimated attitude and height instead of the true ones.

    Each camera ray r (``rays_body`` (K, 3), unit, body axes) meets the flat ground at
    ``h (r_N, r_E) / r_D`` from the aircraft (r in NED); the matcher aligns the ground seen, so the fix
    is off by the difference of those offsets under the true and the used attitude, averaged over the
    footprint's rays (one shift for the whole footprint). The filter models this through the fix's
    attitude Jacobian; what is left after removing it is the matcher's own error (and the map's
    registration error), which the fix covariance describes.
    """
    rays = np.asarray(rays_body, dtype=float).reshape(-1, 3)
    d_true = rays @ c_nb_true.T
    d_used = rays @ c_nb_used.T
    ground_true = height_true_m * d_true[:, 0:2] / d_true[:, 2:3]
    ground_used = height_used_m * d_used[:, 0:2] / d_used[:, 2:3]
    return np.asarray((ground_true - ground_used).mean(axis=0))


def protection_levels_m(pos_cov_ned_m2: np.ndarray) -> np.ndarray:
    """99 % horizontal protection level (m) per epoch of NED position covariances (K, 3, 3)."""
    eig = np.linalg.eigvalsh(pos_cov_ned_m2[:, 0:2, 0:2])[:, -1]
    return HPL_99_FACTOR * np.sqrt(np.maximum(eig, 0.0))


@dataclass(frozen=True)
class CorroborationConfig:
    """Fix-to-fix consistency settings (see the module doc).

    ``window_s``: how far back a corroborating fix may lie (s); ``capture_window_s``: the same when an
    independent view is asked for (s; a fast aircraft needs time to fly half a footprint);
    ``accel_sigma_mps2``: allowance for the trapezoidal displacement in manoeuvres (m/s^2);
    ``probability``: chi-square gate of ``d``.
    """

    window_s: float = 5.0
    capture_window_s: float = 60.0
    accel_sigma_mps2: float = 1.0
    probability: float = 0.99

    def __post_init__(self) -> None:
        if not (
            self.window_s > 0.0
            and self.capture_window_s >= self.window_s
            and self.accel_sigma_mps2 >= 0.0
            and 0.0 < self.probability < 1.0
        ):
            raise ValueError(f"invalid corroboration settings {self}")


@dataclass(frozen=True)
class _Held:
    t_s: float
    z_ne_m: np.ndarray
    cov_ne_m2: np.ndarray
    chol: np.ndarray  # Cholesky factor of cov_ne_m2
    v_cov_m2ps2: np.ndarray
    travel_ne_m: np.ndarray  # the velocity integral up to t_s
    allowance_m: float  # the acceleration allowance summed up to t_s


class FixCorroborator:
    """Remembers the matcher-accepted fixes of the last ``capture_window_s`` and tests each new one."""

    def __init__(self, config: CorroborationConfig | None = None) -> None:
        self.config = config or CorroborationConfig()
        self._gate = chi2_quantile(self.config.probability, 2)
        self._held: deque[_Held] = deque()
        self._t_s = -math.inf
        self._v_ne_mps = np.zeros(2)
        self._travel_ne_m = np.zeros(2)
        self._allowance_m = 0.0

    def observe(self, t_s: float, v_ne_mps: np.ndarray) -> None:
        """Add the filter's horizontal velocity (north, east, m/s) at ``t_s`` (s, not decreasing) to the
        inertial displacement integral; call it at every frame, with or without a fix."""
        if t_s < self._t_s:
            raise ValueError(f"velocity samples must not go back in time ({t_s} s after {self._t_s} s)")
        if math.isfinite(self._t_s):
            dt = t_s - self._t_s
            self._travel_ne_m = self._travel_ne_m + 0.5 * (v_ne_mps + self._v_ne_mps) * dt
            self._allowance_m += self.config.accel_sigma_mps2 * dt * dt / 2.0
        self._t_s = t_s
        self._v_ne_mps = np.array(v_ne_mps, dtype=float)

    def check(
        self,
        t_s: float,
        z_ne_m: np.ndarray,
        cov_ne_m2: np.ndarray,
        v_ne_mps: np.ndarray,
        v_cov_m2ps2: np.ndarray,
        correlated_fraction: float = 0.0,
        correlation_s: float = 1.0,
        min_separation_m: float = 0.0,
        peak_ratio: float = math.inf,
        min_peak_ratio: float = 1.0,
    ) -> tuple[bool, str]:
        """Test a fix (capture time, north/east position in m relative to any fixed origin, its
        covariance, the filter's horizontal velocity and its covariance at that time) against the
        held fixes, then hold it. Returns (corroborated, reason when not). The velocity is
        :meth:`observe`-d at ``t_s`` unless that was done already.

        ``correlated_fraction`` of each fix's covariance is a Gauss-Markov error of correlation time
        ``correlation_s`` shared by neighbouring frames (they see mostly the same ground): it cancels
        in the difference of two fixes by ``exp(-dt / correlation_s)``, so the gate is that much
        tighter than for independent fixes. ``min_separation_m`` > 0 asks for an independent view: only
        held fixes at least that far away (m) from this one, within ``capture_window_s``, count.
        ``min_peak_ratio`` asks the fix's own ``peak_ratio`` (best / second-best correlation peak) to
        be at least that before a consistent fix may pass; the fix is held either way, so it can
        still corroborate a later one."""
        if t_s != self._t_s:
            self.observe(t_s, v_ne_mps)
        independent = min_separation_m > 0.0
        window = self.config.capture_window_s if independent else self.config.window_s
        while self._held and t_s - self._held[0].t_s > self.config.capture_window_s:
            self._held.popleft()
        chol = np.linalg.cholesky(cov_ne_m2)
        best = math.inf
        for held in self._held:
            dt = t_s - held.t_s
            if dt > window or (independent and np.hypot(*(z_ne_m - held.z_ne_m)) < min_separation_m):
                continue
            d = (z_ne_m - held.z_ne_m) - (self._travel_ne_m - held.travel_ne_m)
            accel = self._allowance_m - held.allowance_m
            shared = correlated_fraction * math.exp(-dt / correlation_s)
            cross = chol @ held.chol.T
            s = cov_ne_m2 + held.cov_ne_m2 - shared * (cross + cross.T)
            s += 0.5 * (v_cov_m2ps2 + held.v_cov_m2ps2) * dt * dt + np.eye(2) * accel**2
            best = min(best, mahalanobis2(d, s))
        self._held.append(
            _Held(t_s, z_ne_m.copy(), cov_ne_m2.copy(), chol, v_cov_m2ps2.copy(), self._travel_ne_m, self._allowance_m)
        )
        if best <= self._gate:
            if peak_ratio < min_peak_ratio:
                return False, (
                    f"peak not distinct enough for a filter that cannot judge it (peak ratio {peak_ratio:.3g} < "
                    f"{min_peak_ratio:g})"
                )
            return True, ""
        if math.isinf(best):
            if independent:
                return False, (
                    f"no independent view (the filter is too uncertain to judge a peak, and no fix at least "
                    f"{min_separation_m:.3g} m away in the last {window:g} s)"
                )
            return False, f"uncorroborated (no other fix in the last {window:g} s)"
        return False, f"inconsistent with the inertial motion since earlier fixes (d^2 {best:.3g} > {self._gate:.3g})"


@dataclass(frozen=True)
class SolutionSeparation:
    """The vision-free solution's real-time output that fixes are tested against (see the module doc).

    ``t_s`` (K,) output times (s, increasing); ``ne_m`` (K, 2) horizontal position (north, east, m, in
    the frame of the fixes); ``cov_ne_m2`` (K, 2, 2) its covariance; ``gnss_s`` the times of the
    receiver's position fixes (s, increasing): within ``gnss_in_use_s`` after one, no fix is tested."""

    t_s: np.ndarray
    ne_m: np.ndarray
    cov_ne_m2: np.ndarray
    gnss_s: np.ndarray
    gnss_in_use_s: float
    probability: float = SEPARATION_PROBABILITY

    def __post_init__(self) -> None:
        k = self.t_s.shape[0]
        if self.ne_m.shape != (k, 2) or self.cov_ne_m2.shape != (k, 2, 2):
            raise ValueError(
                f"need (K,), (K, 2), (K, 2, 2) arrays; got {self.t_s.shape}, {self.ne_m.shape}, {self.cov_ne_m2.shape}"
            )
        if not 0.0 < self.probability < 1.0:
            raise ValueError(f"separation probability must be in (0, 1), got {self.probability}")

    @cached_property
    def gate(self) -> float:
        """The chi-square bound of ``d^T S^-1 d`` (2 dof)."""
        return chi2_quantile(self.probability, 2)

    def check(self, t_s: float, z_ne_m: np.ndarray, cov_ne_m2: np.ndarray, other_m2: np.ndarray) -> tuple[bool, str]:
        """Whether a fix (capture time s, north/east m, covariance m^2) agrees with the vision-free
        solution's latest output at or before ``t_s``, with ``other_m2`` (2, 2) the covariance of what
        else moves the fix (m^2); (agrees, reason when not). Before the first output, and while GNSS
        positions arrive, it agrees untested."""
        i = self._reference(t_s)
        if i is None:
            return True, ""
        d = np.asarray(z_ne_m, dtype=float) - self.ne_m[i]
        d2 = mahalanobis2(d, self.cov_ne_m2[i] + cov_ne_m2 + other_m2)
        if d2 <= self.gate:
            return True, ""
        return False, f"separated from the vision-free solution (d^2 {d2:.3g} > {self.gate:.3g})"

    def allows_update(self, t_s: float, before_ne_m: np.ndarray, after_ne_m: np.ndarray, other_m2: np.ndarray) -> bool:
        """Whether an update may move the estimated horizontal position from ``before_ne_m`` to
        ``after_ne_m`` (north/east m) at state time ``t_s`` (s): it may unless the new position lies
        outside the vision-free solution's bound, ``d^T (P_0 + other_m2)^-1 d`` above the gate with
        ``d = after - p_0``, and further outside than the old one (an update that brings a drifted
        estimate back towards the bound is allowed). ``other_m2`` (2, 2): what else separates a correct
        estimate from ``p_0`` (its own covariance before the update, the map's registration), m^2.
        Untested while GNSS positions arrive, like :meth:`check`."""
        i = self._reference(t_s)
        if i is None:
            return True
        s = self.cov_ne_m2[i] + other_m2
        after = mahalanobis2(np.asarray(after_ne_m, dtype=float) - self.ne_m[i], s)
        return after <= self.gate or after <= mahalanobis2(np.asarray(before_ne_m, dtype=float) - self.ne_m[i], s)

    def _reference(self, t_s: float) -> int | None:
        """Index of the vision-free output at or before ``t_s``; None before the first one or while GNSS
        positions arrive (within ``gnss_in_use_s`` after one)."""
        i = int(np.searchsorted(self.t_s, t_s, side="right")) - 1
        g = int(np.searchsorted(self.gnss_s, t_s, side="right")) - 1
        if i < 0 or (g >= 0 and t_s - float(self.gnss_s[g]) < self.gnss_in_use_s):
            return None
        return i
