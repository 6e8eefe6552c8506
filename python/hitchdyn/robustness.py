"""Robustness of a rear-steer design over the trailers a car may tow: a seeded Monte Carlo study.

:func:`montecarlo` samples trailer loadings around the nominal set ``p`` the design was made for
(trailer mass, yaw inertia through its radius of gyration, nose load, trailer-axle and car-tyre
cornering stiffness, and the speed) from a :class:`Distribution`, and for every sample and every
scheme, the design held at the nominal (its gains, its reference vehicle), computes

* the critical speeds of the linear loop (the open loop and the loop under the scheme), by the
  eigenvalue path of :func:`hitchdyn.control.closed_loop_critical_speed`, vectorized over the samples;
* a closed-loop manoeuvre on the exact model with saturating tyres in C++ (``_core.run_cases``),
  and the ISO 9815 pulse steer beside it for the damping of the hitch-angle oscillation;
* ``stable``: the manoeuvre ended with status Ok and the linearized loop at the sample's speed has
  every pole in the open left half-plane.

Every sample draws from its own NumPy ``Generator`` seeded by ``SeedSequence(seed).spawn(n)[i]``,
so a sample's values, and its result, never depend on the executor, the worker or the chunking:
the default runs in-process (the C++ threads of ``run_cases``), a ``concurrent.futures.Executor``
or a ``dask.distributed.Client`` runs chunks of samples as tasks, the parameters travelling as plain
NumPy arrays. docs/robustness.md gives the distributions with their sources and the fields.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, fields as _dc_fields
from typing import Any, Callable, Dict, List, Optional, Tuple

import numpy as np

from . import _core
from ._errors import ParameterError
from ._params import FIELDS, Params, _real
from ._progress import Progress, check_progress, progress_bar

__all__ = ["Distribution", "montecarlo", "MANOEUVRES", "ROADS", "RESULT_FIELDS", "critical_speeds"]

#: Manoeuvres of ``_core.run_cases`` (docs/manoeuvres.md).
MANOEUVRES = ("step", "pulse", "sine", "lane_change", "gust")
#: Road surfaces of the saturating tyre.
ROADS = ("dry", "wet")
#: Controller sample time [s] of every closed-loop case (1 kHz, as the study's runs) and the plant step [s].
TS = 1e-3
DT = 1e-3
#: Length of every case [s] (5 s at 1 ms: 5000 steps).
DURATION = 5.0
#: Scan step [m/s] and range [m/s] of the critical speeds: 0.25 km/h from 10 to 300 km/h (the
#: study's schedule range, as :func:`hitchdyn._control_study.critical_speeds`).
SCAN_STEP = 0.25 / 3.6
U_MIN = 10.0 / 3.6
U_MAX = 300.0 / 3.6
RTOL = 1e-9
#: Most draws of one sample before it is refused (a user distribution whose sets fail validation).
MAX_RESAMPLE = 100
#: Samples per chunk by default (a task of an executor; the in-process run goes chunk by chunk too).
CHUNK_SIZE = 256
_G = 9.81  # [m/s^2]
_FIELD_NAMES = tuple(FIELDS)


# ----------------------------------------------------------------------------- the distribution
@dataclass(frozen=True)
class Distribution:
    """Where the trailer loadings of :func:`montecarlo` come from: each entry a ``(low, high)`` range of
    a uniform draw (``low == high``: held at that value). Sources in docs/robustness.md.

    Attributes
    ----------
    mass_ratio : (float, float)
        Trailer mass over the car's, ``m2 / m1`` [-] (default 0.5 to 1.0: the towing guides' 85 %
        guideline and their 100 % limit above, a half-laden light caravan below).
    radius_of_gyration : (float, float)
        Trailer yaw radius of gyration about its CG [m], ``Iz2 = m2 k^2`` (default 1.2 to 2.2 m: the
        nominal caravan's 1.26 m up to a 7 m body as a uniform box, 2.02 m, and beyond it for
        equipment at the ends).
    nose_load : (float, float)
        Static hitch load over the trailer's weight, ``b2 / l2`` [-] with ``l2`` held (default 0.04
        to 0.10: the NCC towing guide's recommended 5-7 %, one point lighter, up to the 8-10 %
        Australian guidance).
    trailer_tyre, car_tyre : (float, float)
        Factor on the cornering stiffness per unit axle load of the trailer's and of the car's tyres
        against the nominal set's [-] (default 0.733 to 1.267: Gillespie's 11-19 % of the load per
        degree around 15 % for radial tyres). Each axle's stiffness also follows its static load.
    speed : (float, float)
        Forward speed [m/s] (default 80 to 120 km/h: the common towing limits of 80 km/h and 100 km/h
        up to the study's design speed).
    """

    mass_ratio: Tuple[float, float] = (0.5, 1.0)
    radius_of_gyration: Tuple[float, float] = (1.2, 2.2)
    nose_load: Tuple[float, float] = (0.04, 0.10)
    trailer_tyre: Tuple[float, float] = (11.0 / 15.0, 19.0 / 15.0)
    car_tyre: Tuple[float, float] = (11.0 / 15.0, 19.0 / 15.0)
    speed: Tuple[float, float] = (80.0 / 3.6, 120.0 / 3.6)

    def __post_init__(self) -> None:
        bounds = {"mass_ratio": (0.0, 10.0, "-"), "radius_of_gyration": (0.0, 20.0, "m"),
                  "nose_load": (-0.5, 0.5, "-"), "trailer_tyre": (0.0, 10.0, "-"), "car_tyre": (0.0, 10.0, "-"),
                  "speed": (_core.MIN_SPEED, 100.0, "m/s")}
        for f in _dc_fields(self):
            v = getattr(self, f.name)
            lo_b, hi_b, unit = bounds[f.name]
            if not isinstance(v, (tuple, list, np.ndarray)) or np.ndim(v) != 1 or len(v) != 2:
                raise ParameterError(f"{f.name} = {v!r} of the Distribution is invalid: must be a (low, high) pair [{unit}]",
                                     field=f.name, value=v, bound="(low, high)")
            lo, hi = (_real(x, f.name, unit) for x in (v[0], v[1]))
            strict_low = f.name != "nose_load" and f.name != "speed"
            ok_lo = (lo > lo_b) if strict_low else (lo >= lo_b)
            if not (math.isfinite(lo) and math.isfinite(hi) and ok_lo and hi <= hi_b and lo <= hi):
                rel = ">" if strict_low else ">="
                raise ParameterError(f"{f.name} = ({lo:g}, {hi:g}) {unit} of the Distribution is invalid: must be finite, "
                                     f"low <= high, low {rel} {lo_b:g} and high <= {hi_b:g} {unit}", field=f.name,
                                     value=(lo, hi), bound=f"{lo_b:g} {rel[0]}{'=' if rel == '>=' else ''} low <= high <= {hi_b:g} {unit}")
            object.__setattr__(self, f.name, (lo, hi))


_DRAWS = ("mass_ratio", "radius_of_gyration", "nose_load", "trailer_tyre", "car_tyre", "speed")


def _axle_loads(p: Dict[str, float], nose_fraction: float, m2: float) -> Tuple[float, float, float]:
    """Static loads [N] of the car's front and rear axles and the trailer's axle, the hitch load
    ``nose_fraction m2 g`` moving load from the car's front axle onto its rear by the lever of the
    hitch behind the rear axle."""
    n = nose_fraction * m2 * _G
    l1 = p["a1"] + p["b1"]
    overhang = p["c"] - p["b1"]
    front = p["m1"] * _G * p["b1"] / l1 - n * overhang / l1
    rear = p["m1"] * _G * p["a1"] / l1 + n * (l1 + overhang) / l1
    return front, rear, m2 * _G - n


def _sample_one(nom: Dict[str, float], loads0, dist: Distribution, rng: np.random.Generator):
    """One parameter set (12 values), its speed, the draws and the case seed."""
    d = {k: float(rng.uniform(*getattr(dist, k))) for k in _DRAWS}
    l2 = nom["a2"] + nom["b2"]
    m2 = d["mass_ratio"] * nom["m1"]
    b2 = d["nose_load"] * l2
    front, rear, trailer = _axle_loads(nom, d["nose_load"], m2)
    q = dict(nom, m2=m2, Iz2=m2 * d["radius_of_gyration"] ** 2, a2=l2 - b2, b2=b2,
             Cf=nom["Cf"] * front / loads0[0] * d["car_tyre"], Cr=nom["Cr"] * rear / loads0[1] * d["car_tyre"],
             Ct=nom["Ct"] * trailer / loads0[2] * d["trailer_tyre"])
    return q, d


def _sample(p: Params, dist: Distribution, seed: int, idx: np.ndarray):
    """Samples ``idx`` of the stream of ``seed``: (params (k, 12), speeds (k,), draws dict, seeds (k,) uint64,
    resampled (k,) int32). Sample ``i`` draws from ``Generator(PCG64(SeedSequence(seed).spawn(n)[i]))``."""
    nom = p.to_dict()
    l2 = nom["a2"] + nom["b2"]
    loads0 = _axle_loads(nom, nom["b2"] / l2, nom["m2"])
    k = idx.size
    P = np.empty((k, len(_FIELD_NAMES)))
    U = np.empty(k)
    draws = {name: np.empty(k) for name in _DRAWS}
    seeds = np.empty(k, dtype=np.uint64)
    resampled = np.zeros(k, dtype=np.int32)
    for j, i in enumerate(idx):
        rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed, spawn_key=(int(i),))))
        for attempt in range(MAX_RESAMPLE):
            q, d = _sample_one(nom, loads0, dist, rng)
            try:
                _core.ParamsData(**q)
            except ValueError:
                continue
            break
        else:
            raise ParameterError(f"distribution: {MAX_RESAMPLE} draws of sample {int(i)} gave no valid parameter set "
                                 f"(the last: {q})", field="distribution", value=dist,
                                 bound="ranges whose sets pass Params validation")
        resampled[j] = attempt
        P[j] = [q[f] for f in _FIELD_NAMES]
        U[j] = d["speed"]
        for name in _DRAWS:
            draws[name][j] = d[name]
        seeds[j] = rng.integers(0, 2**63, dtype=np.uint64)
    return P, U, draws, seeds, resampled


# ----------------------------------------------------------------------------- the linear loop, vectorized
def _mm(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Stacked 4 x 4 products by elementwise operations in a fixed order (each matrix's result is the
    same bits whatever the stack it sits in)."""
    out = A[..., :, 0, None] * B[..., None, 0, :]
    for k in range(1, A.shape[-1]):
        out = out + A[..., :, k, None] * B[..., None, k, :]
    return out


def _plant(P: np.ndarray):
    """Plant (3) of each row of ``P`` (k, 12) as ``A(u) = Ac + A0 / u + A2 u`` and the rear-steer column
    ``b2`` of B (docs/model.md, section 6): (Ac, A0, A2) each (k, 4, 4), b2 (k, 4)."""
    m1, Iz1, a1, b1, c, m2, Iz2, a2, b2, Cf, Cr, Ct = (P[:, j] for j in range(12))
    l2 = a2 + b2
    k = P.shape[0]
    z = np.zeros(k)
    A1 = np.stack([np.stack([m1 + m2, -m2 * (c + a2), -m2 * a2, z], -1),
                   np.stack([m1 * c, Iz1, z, z], -1),
                   np.stack([-m2 * a2, Iz2 + m2 * a2 ** 2 + m2 * c * a2, Iz2 + m2 * a2 ** 2, z], -1),
                   np.stack([z, z, z, z + 1.0], -1)], -2)
    K0 = np.stack([np.stack([-(Cf + Cr + Ct), -a1 * Cf + b1 * Cr + (c + l2) * Ct, l2 * Ct, z], -1),
                   np.stack([(b1 - c) * Cr - (a1 + c) * Cf, -(a1 * (a1 + c) * Cf - b1 * (c - b1) * Cr), z, z], -1),
                   np.stack([l2 * Ct, -l2 * (c + l2) * Ct, -l2 ** 2 * Ct, z], -1),
                   np.stack([z, z, z, z], -1)], -2)
    K2 = np.stack([np.stack([z, -(m1 + m2), z, z], -1), np.stack([z, -m1 * c, z, z], -1),
                   np.stack([z, m2 * a2, z, z], -1), np.stack([z, z, z, z], -1)], -2)
    Kc = np.stack([np.stack([z, z, z, Ct], -1), np.stack([z, z, z, z], -1), np.stack([z, z, z, -l2 * Ct], -1),
                   np.stack([z, z, z + 1.0, z], -1)], -2)
    Bt = np.stack([Cr, (c - b1) * Cr, z, z], -1)
    inv = np.stack([np.linalg.inv(A1[i]) for i in range(k)]) if k else np.empty((0, 4, 4))
    b2v = _mm(inv, Bt[:, :, None])[..., 0]
    return _mm(inv, Kc), _mm(inv, K0), _mm(inv, K2), b2v


def _gains(sched, u: np.ndarray) -> np.ndarray:
    """``K_x`` at speeds ``u`` (any shape) as the real-time controller applies it: linear interpolation
    inside the schedule's speeds, zero outside (its fallback); ``sched`` None: zero (the open loop)."""
    out = np.zeros(u.shape + (4,))
    if sched is None:
        return out
    speeds, Kx = sched[1], sched[2]
    inside = (u >= speeds[0]) & (u <= speeds[-1])
    for j in range(4):
        out[..., j] = np.where(inside, np.interp(u, speeds, Kx[:, j]), 0.0)
    return out


def _loop(plant, rows: np.ndarray, u: np.ndarray, sched) -> np.ndarray:
    """``A(u) - b2 K_x(u)`` for the plant rows ``rows`` at speeds ``u`` (rows (k,), u (k, m)) -> (k, m, 4, 4)."""
    Ac, A0, A2, b2 = (x[rows] for x in plant)
    uu = u[..., None, None]
    M = Ac[:, None] + A0[:, None] / uu + A2[:, None] * uu
    K = _gains(sched, u)
    return M - b2[:, None, :, None] * K[..., None, :]


def _abscissa(plant, rows: np.ndarray, u: np.ndarray, sched) -> np.ndarray:
    """Largest real part of the poles of ``A(u) - b2 K_x(u)`` (rows (k,), u (k, m)) -> (k, m)."""
    return np.max(np.linalg.eigvals(_loop(plant, rows, u, sched)).real, axis=-1)


#: Rounding bound of the Hurwitz quantities, in units of the double's epsilon times the sum of the
#: magnitudes of their elementary products (a sum of at most 24 products of 4 factors, then the
#: products of d3: the bound is a hundred times what that can round to). Inside it the eigenvalues decide.
HURWITZ_BAND = 1e4 * np.finfo(float).eps


def _m2(M, i, j, k, l, sign=-1.0):
    """The 2 x 2 minor of rows (i, j), columns (k, l) (``sign=+1``: the sum of its two products' magnitudes
    when M holds magnitudes)."""
    return M[..., i, k] * M[..., j, l] + sign * (M[..., i, l] * M[..., j, k])


def _charpoly(M, sign=-1.0):
    """Coefficients ``c1 .. c4`` of ``det(sI - M) = s^4 + c1 s^3 + c2 s^2 + c3 s + c4`` as sums of principal
    minors (``sign=+1`` on magnitudes: the sums of the magnitudes of their elementary products)."""
    neg = sign  # -1: the signed coefficients; +1: every product counted positive
    c1 = (M[..., 0, 0] + M[..., 1, 1] + M[..., 2, 2] + M[..., 3, 3]) * (-1.0 if sign < 0 else 1.0)
    pairs = ((0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3))
    c2 = sum(_m2(M, i, j, i, j, sign) for i, j in pairs)
    c3 = np.zeros_like(c1)
    for a, b, c in ((0, 1, 2), (0, 1, 3), (0, 2, 3), (1, 2, 3)):
        t = M[..., a, a] * _m2(M, b, c, b, c, sign) + neg * (M[..., a, b] * _m2(M, b, c, a, c, sign)) \
            + M[..., a, c] * _m2(M, b, c, a, b, sign)
        c3 = c3 + (-t if sign < 0 else t)
    c4 = np.zeros_like(c1)
    for (k, l) in pairs:  # the Laplace expansion along rows (0, 1)
        rest = tuple(x for x in range(4) if x not in (k, l))
        sg = (-1.0 if (k + l + 1) % 2 else 1.0) if sign < 0 else 1.0
        c4 = c4 + sg * _m2(M, 0, 1, k, l, sign) * _m2(M, 2, 3, rest[0], rest[1], sign)
    return c1, c2, c3, c4


def _unstable(plant, rows: np.ndarray, u: np.ndarray, sched) -> np.ndarray:
    """Whether ``A(u) - b2 K_x(u)`` has a pole with a non-negative real part, as :func:`_abscissa` ``>= 0``
    decides it, by the Lienard-Chipart test of its characteristic polynomial ``s^4 + c1 s^3 + c2 s^2 +
    c3 s + c4`` (every pole in the open left half-plane iff c1, c2, c3, c4 > 0 and d3 = c1 c2 c3 - c3^2 -
    c1^2 c4 > 0), the coefficients as sums of principal minors. Where one of these lies within its
    rounding bound of zero (HURWITZ_BAND) the eigenvalues decide."""
    M = _loop(plant, rows, u, sched)
    c1, c2, c3, c4 = _charpoly(M)
    a1, a2, a3, a4 = _charpoly(np.abs(M), 1.0)
    d3 = c1 * c2 * c3 - c3 * c3 - c1 * c1 * c4
    e3 = a1 * a2 * a3 + a3 * a3 + a1 * a1 * a4
    b = HURWITZ_BAND
    near = ((np.abs(c1) <= b * a1) | (np.abs(c2) <= b * a2) | (np.abs(c3) <= b * a3) | (np.abs(c4) <= b * a4)
            | (np.abs(d3) <= 10.0 * b * e3) | ~np.isfinite(d3))
    out = ~((c1 > 0) & (c2 > 0) & (c3 > 0) & (c4 > 0) & (d3 > 0))
    if np.any(near):
        out[near] = np.max(np.linalg.eigvals(M[near]).real, axis=-1) >= 0
    return out


def _scan_points(sched, u_min: float, u_max: float, step: float) -> np.ndarray:
    """The scan of :func:`hitchdyn.control.closed_loop_critical_speed`: every ``step``, ``u_max``, the
    schedule's speeds and the first speeds past its ends."""
    pts = list(np.arange(u_min, u_max, step)) + [u_max]
    if sched is not None:
        s = sched[1]
        pts += [float(v) for v in s] + [float(np.nextafter(s[0], -np.inf)), float(np.nextafter(s[-1], np.inf))]
    return np.unique(np.clip(np.array(pts), u_min, u_max))


def _first_crossing(f: Callable[[np.ndarray, np.ndarray], np.ndarray], k: int, us: np.ndarray, rtol: float,
                    scan: Optional[Callable[[np.ndarray, np.ndarray], np.ndarray]] = None) -> np.ndarray:
    """Lowest speed [m/s] of each of ``k`` rows at which ``f(rows, u) >= 0`` (f: rows (j,), u (j, m) ->
    (j, m)), on the grid ``us`` and bisected to ``rtol``; inf where there is none. ``scan(rows, u)``, if
    given, decides ``f >= 0`` on the grid (a cheaper test of the same)."""
    out = np.full(k, math.inf)
    rows = np.arange(k)
    block = max(1, 16384 // max(us.size, 1))
    first = np.full(k, -1)
    for s in range(0, k, block):
        r = rows[s:s + block]
        grid = np.broadcast_to(us, (r.size, us.size))
        uns = scan(r, grid) if scan is not None else f(r, grid) >= 0
        has = uns.any(axis=1)
        first[r[has]] = np.argmax(uns[has], axis=1)
    at0 = first == 0
    out[at0] = us[0]
    act = np.flatnonzero(first > 0)
    lo, hi = us[first[act] - 1].copy(), us[first[act]].copy()
    while act.size:
        go = hi - lo > rtol * hi
        if not go.any():
            break
        a, l, h = act[go], lo[go], hi[go]
        mid = 0.5 * (l + h)
        up = f(a, mid[:, None])[:, 0] >= 0
        lo[go] = np.where(up, l, mid)
        hi[go] = np.where(up, mid, h)
    out[act] = hi
    return out


def _reference_crossing(p: Params, sched, us: np.ndarray, rtol: float) -> float:
    """Lowest speed [m/s] at which the reference vehicle of ``p`` (the design's) has a pole with a
    non-negative real part, on the scan ``us`` and bisected; inf if none. Its poles are poles of every
    closed loop (the loop is block triangular), the same for every sample."""
    pd = p._c

    def f(rows, u):
        return np.array([[np.max(np.linalg.eigvals(_core.reference_model(pd, float(v))["A"]).real) for v in row]
                         for row in u])

    return float(_first_crossing(f, 1, us, rtol)[0])


def critical_speeds(P: np.ndarray, schedule=None, *, design_params: Optional[Params] = None, u_min: float = U_MIN,
                    u_max: float = U_MAX, step: float = SCAN_STEP, rtol: float = RTOL) -> np.ndarray:
    """Critical speeds [m/s] of the linear loop for many plants at once (the eigenvalue path,
    vectorized over the rows of ``P``): for each row the lowest speed in ``[u_min, u_max]`` at which
    the loop of plant (3), the schedule's gains as the real-time controller applies them and the
    reference vehicle of ``design_params`` has a pole with a non-negative real part; ``inf`` if it
    is stable throughout. The scan and bisection of
    :func:`hitchdyn.control.closed_loop_critical_speed`, which this equals for one row (tested).

    Parameters
    ----------
    P : array_like (k, 12)
        Parameter sets, in the order of :data:`hitchdyn.FIELDS` (SI units); each must be valid.
    schedule : GainSchedule or None
        ``None``: the open loop, plant (3) alone (no reference vehicle).
    design_params : Params
        The set the schedule was designed for (its reference vehicle); needed with a schedule.
    """
    from .control.schedule import GainSchedule

    P = _param_rows(P)
    if schedule is not None and not isinstance(schedule, GainSchedule):
        raise TypeError(f"schedule must be a GainSchedule or None, got {type(schedule).__name__}")
    if schedule is not None and not isinstance(design_params, Params):
        raise TypeError("design_params must be the hitchdyn.Params the schedule was designed for")
    sched = None if schedule is None else _sched_tuple(schedule)
    return _critical(P, sched, None if design_params is None else design_params.to_dict(), u_min, u_max, step, rtol)


def _critical(P: np.ndarray, sched, nominal: Optional[Dict[str, float]], u_min=U_MIN, u_max=U_MAX, step=SCAN_STEP,
              rtol=RTOL, plant=None) -> np.ndarray:
    plant = _plant(P) if plant is None else plant
    us = _scan_points(sched, u_min, u_max, step)
    out = _first_crossing(lambda r, u: _abscissa(plant, r, u, sched), P.shape[0], us, rtol,
                          scan=lambda r, u: _unstable(plant, r, u, sched))
    if sched is not None:
        out = np.minimum(out, _reference_crossing(Params(**nominal), sched, us, rtol))
    return out


def _param_rows(P) -> np.ndarray:
    P = np.array(P, dtype=float, ndmin=2)
    if P.ndim != 2 or P.shape[1] != len(_FIELD_NAMES):
        raise ParameterError(f"P must have shape (k, {len(_FIELD_NAMES)}) (the fields of hitchdyn.FIELDS), got {P.shape}",
                             field="P", value=P.shape, bound=f"(k, {len(_FIELD_NAMES)})")
    for i, row in enumerate(P):
        try:
            _core.ParamsData(**dict(zip(_FIELD_NAMES, map(float, row))))
        except ValueError as e:
            raise ParameterError(f"P[{i}]: {e}", field="P", value=row, bound="a valid parameter set") from None
    return P


def _sched_tuple(s) -> tuple:
    """A schedule as plain arrays (what travels to a worker): (scheme, speeds, Kx, Kref, Kff)."""
    return (s.scheme, np.array(s.speeds, dtype=float), np.array(s.Kx, dtype=float), np.array(s.Kref, dtype=float),
            np.array(s.Kff, dtype=float))


# ----------------------------------------------------------------------------- the chunk of samples
_OUT_KEYS = ("status", "rows", "t_stop", "peak_hitch_angle", "peak_lateral_acceleration", "peak_rear_steer",
             "hitch_damping", "max_path_error")


def _runner():
    """The batched closed loop of the core (``_core.run_cases``)."""
    fn = getattr(_core, "run_cases", None)
    if fn is None:
        raise RuntimeError("this build of hitchdyn's core has no run_cases (the batched closed loop): rebuild it")
    return fn


def _run_chunk(P: np.ndarray, U: np.ndarray, seeds: np.ndarray, nominal: Dict[str, float], scheds: list,
               manoeuvre: str, road: str, threads: int) -> Dict[str, Any]:
    """Every scheme (and the open loop, first) on the samples of one chunk: plain arrays in, plain arrays
    out (a task of an executor). Returns per scheme the case outputs, the pulse's damping, the
    critical speeds and the abscissa at the sample's speed, and the seconds spent on each part."""
    run_cases = _runner()
    nom = Params(**nominal)
    res: Dict[str, Any] = {"schemes": [], "time_critical": 0.0, "time_cases": 0.0}
    t0 = time.perf_counter()
    plant = _plant(P)
    crit_open = _critical(P, None, None, plant=plant)
    per = []
    for sch in scheds:
        c = _critical(P, sch, nominal, plant=plant)
        here = _abscissa(plant, np.arange(P.shape[0]), U[:, None], sch)[:, 0]
        ref = np.array([np.max(np.linalg.eigvals(_core.reference_model(nom._c, float(u))["A"]).real) for u in U])
        per.append((c, np.maximum(here, ref)))
    here_open = _abscissa(plant, np.arange(P.shape[0]), U[:, None], None)[:, 0]
    res["time_critical"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    for k, sch in enumerate([None] + list(scheds)):
        core = None if sch is None else _core.ControllerCore(nom._c, sch[1], sch[2], sch[3], sch[4], TS,
                                                             _core.ACTUATOR_MAX_ANGLE, _core.ACTUATOR_MAX_RATE)
        kw = dict(road=road, tyre="saturating", seeds=seeds, dt=DT, ratio=int(round(TS / DT)), duration=DURATION,
                  threads=threads, model="exact")
        out = run_cases(core, P, U, manoeuvre, **kw)
        d = {key: np.asarray(out[key]) for key in _OUT_KEYS}
        if manoeuvre == "pulse":
            d["pulse_status"] = d["status"]
        else:
            pulse = run_cases(core, P, U, "pulse", **kw)
            d["hitch_damping"] = np.asarray(pulse["hitch_damping"])
            d["pulse_status"] = np.asarray(pulse["status"])
        if sch is None:
            d["critical_speed_closed"], d["abscissa"] = crit_open, here_open
        else:
            d["critical_speed_closed"], d["abscissa"] = per[k - 1]
        d["critical_speed_open"] = crit_open
        res["schemes"].append(d)
    res["time_cases"] = time.perf_counter() - t0
    return res


# ----------------------------------------------------------------------------- the result table
#: Fields of the result table, in order (units in docs/robustness.md).
RESULT_FIELDS = (("sample", np.int64), ("scheme", "U16"), ("critical_speed_open", np.float64),
                 ("critical_speed_closed", np.float64), ("peak_hitch_angle", np.float64),
                 ("peak_lateral_acceleration", np.float64), ("peak_rear_steer", np.float64),
                 ("hitch_damping", np.float64), ("max_path_error", np.float64), ("stable", np.bool_),
                 ("status", np.int32), ("pulse_status", np.int32), ("t_stop", np.float64),
                 ("abscissa", np.float64), ("u", np.float64)) + tuple((f, np.float64) for f in _FIELD_NAMES) + \
    tuple((f"draw_{d}", np.float64) for d in _DRAWS[:-1]) + (("resampled", np.int32),)


def _table(n_samples: int, names: List[str], chunks, P, U, draws, resampled) -> np.ndarray:
    """The result table: the chunks' outputs at rows ``sample * len(names) + scheme``, then the samples'
    speeds, parameters and draws."""
    ns = len(names)
    out = np.zeros(n_samples * ns, dtype=list(RESULT_FIELDS))
    ok = int(_core.Status.Ok)
    for idx, res in chunks:
        for s, d in enumerate(res["schemes"]):
            rows = (idx[:, None] * ns + s).ravel()
            out["sample"][rows] = idx
            out["scheme"][rows] = names[s]
            for key in ("critical_speed_open", "critical_speed_closed", "peak_hitch_angle", "peak_lateral_acceleration",
                        "peak_rear_steer", "hitch_damping", "max_path_error", "status", "pulse_status", "t_stop",
                        "abscissa"):
                out[key][rows] = d[key]
            out["stable"][rows] = (np.asarray(d["status"]) == ok) & (np.asarray(d["abscissa"]) < 0)
    rows_u = np.repeat(np.arange(n_samples), ns)
    out["u"] = U[rows_u]
    for j, f in enumerate(_FIELD_NAMES):
        out[f] = P[rows_u, j]
    for dname in _DRAWS[:-1]:
        out[f"draw_{dname}"] = draws[dname][rows_u]
    out["resampled"] = resampled[rows_u]
    return out


# ----------------------------------------------------------------------------- executors and progress
def _is_dask_client(ex) -> bool:
    t = type(ex)
    return t.__name__ == "Client" and t.__module__.split(".")[0] == "distributed"


def _check_choice(v, name: str, choices) -> str:
    if not isinstance(v, str) or v not in choices:
        raise ParameterError(f"{name} = {v!r} is invalid: must be one of {', '.join(choices)}", field=name, value=v,
                             bound=", ".join(choices))
    return v


def _int_arg(v, name: str, low: int, high: int) -> int:
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
        raise TypeError(f"{name} must be an integer, got {type(v).__name__}")
    v = int(v)
    if not low <= v <= high:
        raise ParameterError(f"{name} = {v} is invalid: must lie in [{low}, {high}]", field=name, value=v,
                             bound=f"[{low}, {high}]")
    return v


def montecarlo(p: Params, schedule, n: int, seed: int, distribution: Optional[Distribution] = None,
               manoeuvre: str = "lane_change", executor=None, *, road: str = "dry", chunk_size: int = CHUNK_SIZE,
               progress: Progress = None, as_frame: bool = False,
               threads: Optional[int] = None, timings: Optional[dict] = None):
    """Seeded Monte Carlo of a design over sampled trailer loadings (see the module doc).

    Parameters
    ----------
    p : Params
        The nominal set the design was made for; the samples vary its trailer, tyres and speed.
    schedule : GainSchedule or list of GainSchedule
        One per scheme, designed for ``p`` and held for every sample. Their ``scheme`` names the rows
        (distinct; ``"open"`` is the open loop's).
    n : int
        Number of samples, in [1, 10^7].
    seed : int
        Seed of ``np.random.SeedSequence`` (>= 0); sample ``i`` draws from its ``spawn(n)[i]``.
    distribution : Distribution, optional
        Default ``Distribution()`` (documented defaults).
    manoeuvre : str
        One of :data:`MANOEUVRES`; the pulse steer runs beside it for ``hitch_damping``.
    executor : None, concurrent.futures.Executor or dask.distributed.Client
        None: in-process, the core's threads. Otherwise chunks of samples are tasks.
    road : {"dry", "wet"}, keyword-only
    chunk_size : int, keyword-only
        Samples per chunk, in [1, 10^6]; results do not depend on it.
    progress : None, bool or callable, keyword-only
        None/True: a tqdm bar when tqdm is installed (on a Dask client: Dask's progress bar); False:
        none; a callable: called as ``progress(done, total)`` in samples after each chunk.
    as_frame : bool, keyword-only
        Return a pandas DataFrame (the optional ``pandas`` extra) instead of a structured array.
    threads : int, keyword-only
        Threads of each ``run_cases`` call (0: all cores); default 0 in-process, 1 in an executor's task.
    timings : dict, keyword-only
        If given, filled with the seconds spent sampling (``"sampling"``), on the critical speeds
        (``"critical_speeds"``, summed over the chunks) and on the cases (``"cases"``), and the wall time
        (``"total"``).

    Returns
    -------
    ndarray (structured, fields :data:`RESULT_FIELDS`) or pandas.DataFrame
        A row per (sample, scheme), the open loop first for each sample.
    """
    from .control.schedule import GainSchedule

    t_start = time.perf_counter()
    if not isinstance(p, Params):
        raise TypeError(f"p must be a hitchdyn.Params, got {type(p).__name__}")
    scheds = [schedule] if isinstance(schedule, GainSchedule) else schedule
    if not isinstance(scheds, (list, tuple)) or not all(isinstance(s, GainSchedule) for s in scheds):
        raise TypeError("schedule must be a GainSchedule or a list of them")
    names = ["open"] + [s.scheme for s in scheds]
    if len(set(names)) != len(names):
        raise ParameterError(f"schedule: the schemes {names[1:]} must be distinct and not 'open'", field="schedule",
                             value=names[1:], bound="distinct scheme names")
    n = _int_arg(n, "n", 1, 10**7)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or int(seed) < 0:
        raise ParameterError(f"seed = {seed!r} is invalid: must be an integer >= 0", field="seed", value=seed, bound=">= 0")
    dist = Distribution() if distribution is None else distribution
    if not isinstance(dist, Distribution):
        raise TypeError(f"distribution must be a hitchdyn.robustness.Distribution, got {type(dist).__name__}")
    manoeuvre = _check_choice(manoeuvre, "manoeuvre", MANOEUVRES)
    road = _check_choice(road, "road", ROADS)
    chunk_size = _int_arg(chunk_size, "chunk_size", 1, 10**6)
    check_progress(progress)
    if as_frame:
        try:
            import pandas as pd
        except ImportError:
            raise ImportError("montecarlo(as_frame=True) needs pandas: install the extra, pip install 'hitchdyn[pandas]'") from None
    if timings is not None and not isinstance(timings, dict):
        raise TypeError(f"timings must be a dict or None, got {type(timings).__name__}")
    dask = _is_dask_client(executor)
    if not (executor is None or dask or hasattr(executor, "submit")):
        raise TypeError("executor must be None, a concurrent.futures.Executor or a dask.distributed.Client, "
                        f"got {type(executor).__name__}")
    threads = (0 if executor is None else 1) if threads is None else _int_arg(threads, "threads", 0, 4096)
    _runner()

    t0 = time.perf_counter()
    P, U, draws, seeds, resampled = _sample(p, dist, int(seed), np.arange(n))
    t_sampling = time.perf_counter() - t0
    nominal = p.to_dict()
    st = [_sched_tuple(s) for s in scheds]
    idxs = [np.arange(a, min(a + chunk_size, n)) for a in range(0, n, chunk_size)]
    args = [(P[i], U[i], seeds[i], nominal, st, manoeuvre, road, threads) for i in idxs]
    results: List[Any] = [None] * len(idxs)
    if executor is None:
        upd, close, _ = progress_bar(progress, n, "montecarlo", "sample")
        try:
            for k, a in enumerate(args):
                results[k] = _run_chunk(*a)
                upd(idxs[k].size)
        finally:
            close()
    elif dask:
        from distributed import as_completed, progress as dask_progress

        futs = [executor.submit(_run_chunk, *a, pure=False) for a in args]
        if callable(progress):
            where = {f.key: k for k, f in enumerate(futs)}
            done = 0
            for f in as_completed(futs):
                done += idxs[where[f.key]].size
                progress(done, n)
        elif progress is not False:
            dask_progress(futs)
        results = executor.gather(futs)
    else:
        import concurrent.futures as cf

        upd, close, _ = progress_bar(progress, n, "montecarlo", "sample")
        try:
            pending = {executor.submit(_run_chunk, *a): k for k, a in enumerate(args)}
            for fut in cf.as_completed(pending):
                results[pending[fut]] = fut.result()
                upd(idxs[pending[fut]].size)
        finally:
            close()
    table = _table(n, names, list(zip(idxs, results)), P, U, draws, resampled)
    if timings is not None:
        timings.update(sampling=t_sampling, critical_speeds=float(sum(r["time_critical"] for r in results)),
                       cases=float(sum(r["time_cases"] for r in results)), total=time.perf_counter() - t_start)
    if as_frame:
        return pd.DataFrame({name: table[name] for name in table.dtype.names})
    return table
