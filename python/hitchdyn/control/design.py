"""Stability control by rear-wheel steer: reference vehicle, Riccati/LQR, the paper's three
feedback schemes, gain schedules and the real-time controller (SAE 2003-01-1321, eqs. 4-12).

The control problem (eqs. 8, 9)
-------------------------------
Plant (3) with the rear steer ``delta_r`` as the control and the driver's front steer ``delta_f``
as an exogenous input, ``x_dot = A x + B1 delta_f + B2 delta_r``, ``x = [v, r, phi, theta]``.
The reference vehicle (eq. 5), ``x_ref = [v_d, r_d]``, is the car alone with the zero-sideslip
4WS law, driven by the same ``delta_f``. The paper's cost (8) penalises

    e = [phi, theta - theta_dss, v - v_d, r - r_d],   theta_dss = f(u) delta_f   (eq. 7)

with ``W = diag(1, w1, w2, w3)``. Two changes make it a well-posed design problem:

* **The control weight rho.** The paper's (8) has no ``delta_r`` term. Without one the LQR
  problem is singular (the Riccati equation needs ``R > 0``): the optimal gain would be
  unbounded, and the rear steer would saturate at once. We add ``rho delta_r^2``; ``rho`` sets
  how hard the rear wheels may work.
* **Deviation coordinates.** A constant driver steer makes the infinite-horizon cost diverge:
  one rear steer cannot null four errors in steady state (the trailer's steady angle, the
  sideslip and the yaw rate of the reference cannot all be met at once). So for each
  ``delta_f`` we choose the steady rear steer ``delta_r,ss = k_ss delta_f`` that minimises the
  steady-state integrand ``e_ss' W e_ss + rho delta_r,ss^2``, and design on the deviations
  ``z~ = z - z_ss``, ``delta_r~ = delta_r - delta_r,ss`` of the augmented state
  ``z = [x, x_ref]`` from that steady state. The cost ``int e~' W e~ + rho delta_r~^2`` is then
  finite, and a step steer is an initial deviation ``z~(0) = -z_ss``. With the deviation law
  ``delta_r~ = -K_x x~ - K_xr x~_ref`` the physical law is

      delta_r = K_ff delta_f + K_ref x_ref - K_x x,
      K_ref = -K_xr,   K_ff = k_ss + K_x x_ss + K_xr x_ref,ss   (per unit delta_f),

  which reaches the chosen steady state for every stabilising gain.

The three schemes (eqs. 10-12) restrict ``K_x``: ``"vehicle"`` acts on ``v, r`` only, ``"trailer"``
on ``phi, theta`` only, ``"full"`` on all four. The feedforward (``K_ff``, ``K_ref``) is formed
the same way in all three (the reference states live in the controller, so ``K_ref`` is free in
every scheme), so they compare fairly. ``"full"`` is the LQR solution (optimal for every
``X0``, so it also minimises the cost below); the partial schemes are *structured* gains, found
by minimising the step-steer cost ``J = trace(P X0)`` over gains of that structure, ``X0 = z~(0) z~(0)' + 0.01 D`` (the step's deviation, plus 1 % of a step-sized
deviation on every state, ``D`` diagonal, so that no closed-loop mode goes unweighted: with the
rank-one ``X0`` alone the structured optimum can drive a mode the step hardly excites to the
stability boundary), with the analytic gradient

    dJ/dK = 2 (rho K - B_u' P) L,   Acl' P + P Acl + Qz + rho K'K = 0,   Acl L + L Acl' + X0 = 0.

Default weights (:func:`default_weights`) follow Bryson's rule from engineering limits
(:mod:`hitchdyn.control.limits`): each error term and the rear steer are divided by their largest
acceptable value per degree of front step. :func:`energy_weights` keeps hitchdyn 0.1's scaling
(each error term scaled to count like the hitch-rate term in the open-loop step), for comparison.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Optional, Sequence, Tuple, Union

import numpy as np

from .. import _core
from .._errors import ParameterError
from .._model import _float_array, _params, kph
from .._params import Params, _check_speed, _real
from ._optimise import _minimise
from ._problem import _Problem, _closed, _cost_grad, _lyapunov, _problem, _stable
from .lqr import lqr
from .limits import Limits, limits as _limits
from .reference import zero_sideslip_ratio

__all__ = ["SCHEMES", "Design", "default_weights", "design", "energy_weights", "step_cost"]

#: The feedback schemes of the paper: eq. (10) vehicle states, (11) trailer states, (12) all.
SCHEMES = ("vehicle", "trailer", "full", "hitch_rate")
_MASKS = {
    "vehicle": (1, 1, 0, 0),     # eq. (10): v, r
    "trailer": (0, 0, 1, 1),     # eq. (11): phi, theta
    "full": (1, 1, 1, 1),        # eq. (12)
    "hitch_rate": (0, 0, 1, 0),  # Fig. 13's caption: hitch-angle rate only
}


def _weights_arg(weights) -> Tuple[float, float, float]:
    try:
        items = list(weights)
    except TypeError:
        raise TypeError(f"weights must be a sequence (w1, w2, w3) of real numbers, got {type(weights).__name__}") from None
    w = tuple(_real(x, f"weights[{i}]") for i, x in enumerate(items))
    if len(w) != 3:
        raise ValueError(f"weights must be (w1, w2, w3), got {len(w)} values")
    for i, x in enumerate(w):
        if not (math.isfinite(x) and x >= 0.0):
            raise ValueError(f"weights[{i}] (w{i + 1}) = {x} is invalid: must be finite and >= 0")
    return w  # type: ignore[return-value]


def _rho_arg(rho) -> float:
    r = _real(rho, "rho")
    if not (math.isfinite(r) and r > 0.0):
        raise ValueError(f"rho = {r} is invalid: must be finite and > 0 (the LQR needs a positive control weight)")
    return r


def default_weights(limits: Union[str, Limits, None] = None) -> Tuple[Tuple[float, float, float], float]:
    """Weights ``(w1, w2, w3)`` and control weight ``rho`` of the cost (8) by Bryson's rule.

    Parameters
    ----------
    limits : Limits or str, optional
        The engineering limits (:class:`hitchdyn.control.Limits`) or a named set (``"default"``,
        ``"stability_first"``); default :data:`hitchdyn.control.DEFAULT_LIMITS`.

    Returns
    -------
    weights : tuple of 3 floats
        Of ``(theta - theta_dss)^2``, ``(v - v_d)^2``, ``(r - r_d)^2``, the weight of ``phi^2`` being 1.
    rho : float
        Of ``delta_r~^2`` (rad^-2 scaled like the rest).
    """
    return _limits(limits).weights()


def energy_weights(p: Params, u: Optional[float] = None, T_rho: float = 1.0) -> Tuple[Tuple[float, float, float], float]:
    """hitchdyn 0.1's weights ``(w1, w2, w3)`` and ``rho`` of the cost (8), kept for comparison.

    Each error term is scaled to count as much as the hitch-rate term ``phi^2`` (weight 1) in a
    typical step steer: the step response of the car-trailer combination under the 4WS open-loop
    law ``delta_r = Kf delta_f`` (the reference vehicle's own law). With ``E_i = int (e_i -
    e_i,ss)^2 dt`` of that response (by a Lyapunov equation), ``w_i = E_phi / E_i``; and
    ``rho = E_phi / T_rho``, so that a rear-steer deviation the size of the front step, held for
    ``T_rho``, costs as much as the hitch-rate term.

    Parameters
    ----------
    p : Params
    u : float, optional
        Speed of the scaling [m/s]; default 80 km/h, halved until the open-loop combination
        is stable there (the energies need a stable response). Using one speed for the whole
        schedule keeps the cost the same function at every speed.
    T_rho : float
        Time constant of the control weight [s], > 0.

    Returns
    -------
    weights : tuple of 3 floats
    rho : float
    """
    u = kph(80.0) if u is None else _check_speed(u)
    T_rho = _real(T_rho, "T_rho", "s")
    if not (math.isfinite(T_rho) and T_rho > 0):
        raise ValueError(f"T_rho = {T_rho} s is invalid: must be > 0 s")
    while True:
        A, B = _core.linear_model(_params(p), u)
        if np.max(np.linalg.eigvals(A).real) < 0:
            break
        u = u / 2
        if u < _core.MIN_SPEED:
            raise ValueError("energy_weights: the combination is unstable at every speed tried; pass weights and rho")
    Kf = zero_sideslip_ratio(p, u)
    singular = (f"energy_weights: the step-response energies are not computable in double precision at u = {u} m/s "
                "(the open loop's poles span too wide a range); pass weights and rho (IllConditioned)")
    with np.errstate(all="ignore"):  # an extreme set overflows here: checked below
        prob = _problem(p, u, (1.0, 1.0, 1.0), 1.0)
        Acl = prob.Az  # open loop: delta_r = Kf delta_f is constant, so the deviations obey z~' = Az z~
        # steady state and initial deviation under delta_r = Kf delta_f
        zss = -np.linalg.solve(prob.Az, prob.Bd[:, 0] + prob.Bu[:, 0] * Kf)
        E = np.zeros(4)
        for i in range(4):
            c = prob.Ce[i]
            P = _lyapunov(Acl.T, -np.outer(c, c))
            if P is None:
                raise ValueError(singular)
            E[i] = float(zss @ P @ zss)
    # energies are >= 0; a negative or non-finite one is rounding error swamping the integral
    if not (np.all(np.isfinite(E)) and np.all(E >= 0) and E[0] > 0):
        raise ValueError(singular)
    Ephi = E[0]
    w = tuple(float(Ephi / e) if e > 0 else 1.0 for e in E[1:])
    return w, float(Ephi / T_rho)  # type: ignore[return-value]


def step_cost(prob_or_design, K=None) -> float:
    """Step-steer cost ``trace(P X0)`` of a design (or of gain ``K`` on its problem); inf if unstable
    (or so near the stability boundary, relative to the fastest pole, that the cost is singular in
    double precision). A ``K`` whose closed loop ``A - B K`` overflows is refused (ParameterError)."""
    if not isinstance(prob_or_design, (Design, _Problem)):
        raise TypeError(f"prob_or_design must be a Design, got {type(prob_or_design).__name__}")
    prob = prob_or_design._problem if isinstance(prob_or_design, Design) else prob_or_design
    K = prob_or_design.K_dev if K is None else _float_array(K, "K")
    if K.shape != (6,) or not np.all(np.isfinite(K)):
        raise ValueError(f"K must be a finite deviation gain of shape (6,), got shape {K.shape}")
    with np.errstate(over="ignore", invalid="ignore"):
        Acl = _closed(prob, K)
    if not np.all(np.isfinite(Acl)):
        # a gain so large that A - B K overflows: neither its stability nor its cost can be told
        raise ParameterError(f"step_cost: K = {K.tolist()} overflows the closed loop A - B K in double precision "
                             f"(NonFinite)", field="K", value=K.tolist(), bound="A - B K finite")
    if not _stable(Acl):
        return math.inf
    return _cost_grad(prob, K)[0]


@dataclass(frozen=True, eq=False)
class Design:
    """A rear-steer design at one speed: ``delta_r = K_ff delta_f + K_ref x_ref - K_x x``.

    Attributes
    ----------
    scheme : str
        ``"vehicle"`` (eq. 10), ``"trailer"`` (eq. 11), ``"full"`` (eq. 12) or ``"hitch_rate"``.
    u : float
        Design speed [m/s].
    Kx : ndarray (4,)
        State gain on ``[v, r, phi, theta]`` (zero outside the scheme's structure).
    Kref : ndarray (2,)
        Gain on the reference state ``[v_d, r_d]``.
    Kff : float
        Feedforward from ``delta_f`` [rad/rad].
    K_dev : ndarray (6,)
        The deviation-coordinate gain ``[K_x, K_xr]`` (``delta_r~ = -K_dev z~``).
    cost : float
        Step-steer cost ``trace(P X0)`` per unit step of ``delta_f`` (rad^-2 scaled).
    poles : ndarray (4,)
        Closed-loop poles of the car-trailer part, ``eig(A - B2 K_x)`` (the reference's own
        poles, ``eig(Ar)``, are the other two of the 6-state loop).
    kss : float
        Steady rear steer per unit ``delta_f``.
    weights : tuple
        ``(w1, w2, w3)``.
    rho : float
        Control weight.
    iterations : int
        Optimiser iterations (0 for ``"full"``, solved by the Riccati equation).
    gradient : float
        Relative gradient at the result, ``max |dJ/dk_i| |k_i| / J`` over the free gains.
    """

    scheme: str
    u: float
    Kx: np.ndarray
    Kref: np.ndarray
    Kff: float
    K_dev: np.ndarray
    cost: float
    poles: np.ndarray
    kss: float
    weights: Tuple[float, float, float]
    rho: float
    iterations: int = 0
    gradient: float = 0.0
    _problem: Optional[_Problem] = field(default=None, repr=False, compare=False)

    @property
    def closed_loop(self) -> np.ndarray:
        """The 4 x 4 car-trailer closed-loop matrix ``A - B2 K_x``."""
        return self._problem.Az[:4, :4] - self._problem.Bu[:4] @ self.Kx.reshape(1, 4)


def _from_dev(prob: _Problem, scheme: str, K: np.ndarray, cost: float, it: int, gnorm: float,
              weights, rho) -> Design:
    Kx = K[:4].copy()
    Kxr = K[4:].copy()
    Kff = float(prob.kss + K @ prob.zss)
    Acl4 = prob.Az[:4, :4] - prob.Bu[:4] @ Kx.reshape(1, 4)
    return Design(scheme=scheme, u=prob.u, Kx=Kx, Kref=-Kxr, Kff=Kff, K_dev=K.copy(), cost=float(cost),
                  poles=np.linalg.eigvals(Acl4), kss=prob.kss, weights=tuple(weights), rho=float(rho),
                  iterations=it, gradient=gnorm, _problem=prob)


def design(p: Params, u: float, scheme: str = "full", weights: Optional[Sequence[float]] = None,
           rho: Optional[float] = None, K0: Optional[np.ndarray] = None,
           limits: Union[str, Limits, None] = None) -> Design:
    """Design the rear-steer law of one scheme at speed ``u`` for the cost (8) (see module doc).

    Parameters
    ----------
    p : Params
    u : float
        Design speed [m/s].
    scheme : {"vehicle", "trailer", "full", "hitch_rate"}
        Which states ``K_x`` may use: eq. (10) ``v, r``; eq. (11) ``phi, theta``; eq. (12) all;
        or ``phi`` alone (Fig. 13's hitch-angle-rate feedback).
    weights : (w1, w2, w3), optional
        Weights of ``(theta - theta_dss)^2``, ``(v - v_d)^2``, ``(r - r_d)^2``; the weight of
        ``phi^2`` is 1. Default: :func:`default_weights`.
    rho : float, optional
        Weight of ``delta_r^2`` (the paper omits it; the problem needs it, see module doc).
        Default: :func:`default_weights`.
    K0 : ndarray (6,), optional
        Starting deviation gain for the structured schemes (e.g. the design at a nearby speed).
    limits : Limits or str, optional
        Engineering limits that give ``weights`` and ``rho`` by Bryson's rule where they are not
        given (:func:`default_weights`); default :data:`hitchdyn.control.DEFAULT_LIMITS`.

    Returns
    -------
    Design
    """
    _scheme(scheme)
    u = _check_speed(u)
    _params(p)
    weights = None if weights is None else _weights_arg(weights)
    rho = None if rho is None else _rho_arg(rho)
    if K0 is not None:
        K0 = _float_array(K0, "K0")
        if K0.size != 6 or not np.all(np.isfinite(K0)):
            raise ValueError(f"K0 must be a finite deviation gain of 6 values, got shape {K0.shape}")
    if weights is None or rho is None:
        dw, dr = default_weights(limits)
        weights = dw if weights is None else weights
        rho = dr if rho is None else rho
    with np.errstate(all="ignore"):
        prob = _problem(p, u, weights, rho)
    if not all(np.all(np.isfinite(a)) for a in (prob.Qz, prob.X0, prob.zss, prob.kss)):
        raise ValueError(f"design: the cost (8) is not finite in double precision for weights = {weights}, "
                         f"rho = {rho} at u = {u} m/s (NonFinite)")
    # The solver's PBH test stays on (no RiccatiOptions::stabilizable_known): nothing above shows
    # (Az, Bu) stabilizable for the parameter set given (above the critical speed the trailer's mode
    # is unstable, and nothing here checks that the rear steer reaches it), and the test costs about
    # 2 us of a 6-state solve.
    Kfull, S, _ = lqr(prob.Az, prob.Bu, prob.Qz, np.array([[rho]]))
    Kfull = Kfull.reshape(6)
    if scheme == "full":
        with np.errstate(all="ignore"):
            return _finite_design(_from_dev(prob, scheme, Kfull, float(np.trace(S @ prob.X0)), 0, 0.0, weights, rho))
    free = np.array(list(_MASKS[scheme]) + [1, 1], dtype=bool)
    starts = []
    if K0 is not None:
        starts.append(K0.reshape(6) * free)
    starts += [Kfull * free, np.concatenate([np.zeros(4), Kfull[4:]]), np.zeros(6)]
    with np.errstate(all="ignore"):  # overflow on an extreme set: the result is checked by _finite_design
        start = next((k for k in starts if _stable(_closed(prob, k))), None)
        if start is None:
            raise ValueError(f"design: no stabilising start for the {scheme!r} structure at u = {u} m/s")
        scale = np.maximum(np.abs(Kfull), 1e-3 * np.max(np.abs(Kfull)))
        K, J, it, gnorm = _minimise(prob, free, start, scale)
        return _finite_design(_from_dev(prob, scheme, K, J, it, gnorm, weights, rho))


def _finite_design(d: Design) -> Design:
    """The design, if every number in it is finite (else the computation overflowed: ValueError)."""
    if not all(np.all(np.isfinite(v)) for v in (d.Kx, d.Kref, d.Kff, d.K_dev, d.cost, d.poles, d.kss, d.gradient)):
        raise ValueError(f"design: the {d.scheme!r} design at u = {d.u} m/s is not finite in double precision (NonFinite)")
    return d


def _finite(v, name: str, unit: str = "") -> float:
    x = _real(v, name, unit)
    if not math.isfinite(x):
        raise ValueError(f"{name} = {x} {unit} is invalid: must be finite")
    return x


def _scheme(scheme) -> str:
    if not isinstance(scheme, str) or scheme not in _MASKS:
        raise ValueError(f"scheme = {scheme!r} is invalid: must be one of {', '.join(map(repr, _MASKS))}")
    return scheme
