"""Maps of steady states over steer and speed, and the steady hitch-angle gain of the linear model."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._errors import HitchdynError, NoEquilibriumError
from ._model import _float_array, _model, equilibrium, forces, linear_model
from ._params import Params, _real


#: Bounds of the linear-tyre assumption used to flag operating points: largest slip angle
#: [rad] (4 degrees) and largest lateral acceleration [m/s^2] (0.4 g).
LINEAR_TYRE_SLIP = math.radians(4.0)
LINEAR_TYRE_AY = 0.4 * 9.81


@dataclass(frozen=True)
class EquilibriumMap:
    """Steady states over a list of steer inputs (Figs. 6, 7).

    Attributes
    ----------
    x : ndarray (n, 4)
        ``[v, r, 0, theta]`` (NaN where there is no steady state on the physical branch).
    ok : ndarray (n,) bool
        A steady state was found.
    ay : ndarray (n,)
        Lateral acceleration ``u r`` [m/s^2].
    alpha : ndarray (n, 3)
        Slip angles front, rear, trailer [rad].
    linear_tyres : ndarray (n,) bool
        Within the linear-tyre bounds: every ``|alpha| <= LINEAR_TYRE_SLIP`` (4 deg) and
        ``|ay| <= LINEAR_TYRE_AY`` (0.4 g).
    """

    u: np.ndarray
    delta: np.ndarray
    x: np.ndarray
    ok: np.ndarray
    ay: np.ndarray
    alpha: np.ndarray
    linear_tyres: np.ndarray
    model: str


def equilibrium_map(p: Params, u, delta, model: str = "nonlinear") -> EquilibriumMap:
    """Steady states at speeds ``u`` [m/s] and steers ``delta`` [rad] (broadcast to (n,) and (n, 3)).

    Each point is solved on the physical branch (:func:`hitchdyn.equilibrium`); a point past the
    branch's fold gets ``ok = False`` and NaN.
    """
    model = _model(model)
    d = np.atleast_2d(_float_array(delta, "delta"))
    uu = np.atleast_1d(_float_array(u, "u"))
    if d.ndim != 2 or d.shape[1] != 3:
        raise ValueError(f"delta must have shape (3,) or (n, 3), got {np.shape(delta)}")
    if uu.ndim != 1:
        raise ValueError(f"u must be a speed or have shape (n,), got {np.shape(u)}")
    n = max(d.shape[0], uu.shape[0])
    if d.shape[0] not in (1, n) or uu.shape[0] not in (1, n):
        raise ValueError(f"u (shape {uu.shape}) and delta (shape {d.shape}) do not broadcast to (n,) and (n, 3)")
    d = np.broadcast_to(d, (n, 3))
    uu = np.broadcast_to(uu, (n,))
    x = np.full((n, 4), np.nan)
    ok = np.zeros(n, dtype=bool)
    ay = np.full(n, np.nan)
    alpha = np.full((n, 3), np.nan)
    for k in range(n):
        try:
            xe = equilibrium(p, float(uu[k]), d[k], model=model)
        except NoEquilibriumError:
            continue
        f = forces(p, float(uu[k]), xe, d[k], model=model)
        x[k] = xe
        ok[k] = True
        ay[k] = f["ay"]
        alpha[k] = [f["alpha_f"], f["alpha_r"], f["alpha_t"]]
    lin = ok & np.all(np.abs(np.nan_to_num(alpha, nan=np.inf)) <= LINEAR_TYRE_SLIP, axis=1) & \
        (np.abs(np.nan_to_num(ay, nan=np.inf)) <= LINEAR_TYRE_AY)
    return EquilibriumMap(u=np.array(uu), delta=np.array(d), x=x, ok=ok, ay=ay, alpha=alpha, linear_tyres=lin,
                          model=model)


def _linear_tyre_use(eq: EquilibriumMap) -> np.ndarray:
    """How far each steady state of ``eq`` uses the linear-tyre range: the larger of the largest
    ``|alpha| / LINEAR_TYRE_SLIP`` and ``|ay| / LINEAR_TYRE_AY`` (<= 1 within the bounds; NaN where there is no
    steady state). ``eq.linear_tyres`` is exactly ``use <= 1``."""
    with np.errstate(invalid="ignore"):
        return np.maximum(np.max(np.abs(eq.alpha), axis=1) / LINEAR_TYRE_SLIP, np.abs(eq.ay) / LINEAR_TYRE_AY)


def _linear_tyre_exit(x, eq: EquilibriumMap) -> float:
    """Where the branch of ``eq`` along ``x`` (ascending, the first point within the bounds) leaves the
    linear-tyre range: ``use`` of :func:`_linear_tyre_use` interpolated linearly to 1 between the last point
    within the bounds and the first past them; NaN when no point is past them or none is within."""
    x = np.asarray(x, dtype=float)
    lin = np.asarray(eq.linear_tyres, dtype=bool)
    if lin.size == 0 or not lin[0] or lin.all():
        return math.nan
    k = int(np.argmin(lin))  # the first point past the bounds
    use = _linear_tyre_use(eq)
    if not np.isfinite(use[k]):
        return float(x[k - 1])
    a, b = use[k - 1], use[k]
    return float(x[k - 1] + (1.0 - a) * (x[k] - x[k - 1]) / (b - a))


def hitch_angle_gain_at_ratio(p: Params, u: float, kf: float = 0.0) -> float:
    """Steady hitch angle per unit front steer of eq. (3), ``theta_ss / delta_f`` [rad/rad], with the
    rear steer held at the fixed ratio ``kf = delta_r / delta_f`` (the default 0 is 2WS).

    With ``kf = hitchdyn.zero_sideslip_ratio(p, u)`` this is eq. (7), which
    :func:`hitchdyn.hitch_angle_gain` gives under the 4WS law (in the core).
    """
    kf = _real(kf, "kf")
    if not math.isfinite(kf):
        raise ValueError(f"kf = {kf} is invalid: must be finite")
    A, B = linear_model(p, u)
    xs = _steady_state(A, B[:, 0] + kf * B[:, 1], "hitch_angle_gain_at_ratio", f" at u = {float(u)!r} m/s")
    return float(xs[3])


#: Largest condition number of the equilibrated state matrix for which a steady state is returned: the
#: solve then carries at least about 8 correct digits (condition number times the unit roundoff).
STEADY_STATE_COND_MAX = 1e8


def _steady_state(A: np.ndarray, b: np.ndarray, what: str, where: str = "") -> np.ndarray:
    """The steady state x of x_dot = A x + b (A x = -b), or a refusal when A is singular or too
    ill-conditioned for x to be trusted (:class:`HitchdynError`, message ending in ``(IllConditioned)``),
    or when x overflows (``(NonFinite)``).

    Rows and then columns of A are scaled by powers of 2 (exact) so that the condition number measures
    the problem and not the units of the states.
    """
    def pow2(m: np.ndarray) -> np.ndarray:
        with np.errstate(divide="ignore"):
            e = np.round(np.log2(m))
        return np.where(np.isfinite(e), np.exp2(-np.clip(e, -1000, 1000)), 1.0)

    r = pow2(np.max(np.abs(A), axis=1))
    As = A * r[:, None]
    c = pow2(np.max(np.abs(As), axis=0))
    As = As * c[None, :]
    sv = np.linalg.svd(As, compute_uv=False)
    cond = sv[0] / sv[-1] if sv[-1] > 0 else math.inf
    if not cond <= STEADY_STATE_COND_MAX:
        raise HitchdynError(f"{what}: no unique steady state{where}: the state matrix is singular to working precision "
                            f"(condition number {cond:.3g} after equilibration, must be <= {STEADY_STATE_COND_MAX:g}) "
                            "(IllConditioned)")
    with np.errstate(over="ignore", invalid="ignore"):
        x = -c * np.linalg.solve(As, r * b)
    if not np.all(np.isfinite(x)):
        raise HitchdynError(f"{what}: the steady state{where} overflows double precision (NonFinite)")
    return x
