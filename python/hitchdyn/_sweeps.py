"""Modal sweeps over one variable, two-variable stability maps, the critical speed and the trailer damping.

The eigen-decompositions along a sweep or a grid and the critical-speed search run in the C++ core,
one call per batch; this module shapes the results. When a progress is reported (``progress=``, see
:mod:`hitchdyn._progress`), a batch whose points are independent runs as consecutive core calls over
blocks of its points (rows of a grid), whose results are the one call's bit for bit.
"""

from __future__ import annotations

import math
import operator
from dataclasses import dataclass
from typing import Optional, Tuple

import numpy as np

from . import _core
from ._modal import LABELS, _label, _pair
from ._model import _check_memory, _flag, _float_array, _params
from ._params import Params, _check_speed, _real
from ._progress import Progress, check_progress, progress_bar, wants_parts


@dataclass(frozen=True)
class Sweep:
    """A modal sweep: column ``i`` of every array is one tracked branch (root-locus curve).

    Attributes
    ----------
    name : str
        The swept variable (``"u"``, a field, or ``"b2/l2"``).
    values : ndarray (n,)
        Its values (SI; ``b2/l2`` is a fraction).
    u : float or None
        The fixed speed [m/s] (None for a speed sweep).
    eigenvalues, damping, natural_frequency, damped_frequency : ndarray (n, N)
    trailer_share : ndarray (n, N) or None
        None for a sweep of the poles only (``what="poles"``).
    labels : ndarray (n, N) of int, or None
        0 vehicle, 1 trailer, -1 where the point failed; None for a sweep of the poles only.
    status : ndarray (n,) of int
        0 where the point is valid.
    model : str
        ``"linear"`` (eq. 3) or ``"bicycle"`` (vehicle only).
    """

    name: str
    values: np.ndarray
    u: Optional[float]
    eigenvalues: np.ndarray
    damping: np.ndarray
    natural_frequency: np.ndarray
    damped_frequency: np.ndarray
    trailer_share: Optional[np.ndarray]
    labels: Optional[np.ndarray]
    status: np.ndarray
    model: str

    def _need_labels(self) -> np.ndarray:
        if self.labels is None:
            raise ValueError("this sweep holds the poles only (what='poles'): the mode labels need "
                             "sweep(..., what='modes')")
        return self.labels

    def branch_labels(self) -> Tuple[str, ...]:
        """The label of each branch (the one it has at most points)."""
        self._need_labels()
        out = []
        for i in range(self.labels.shape[1]):
            col = self.labels[:, i]
            col = col[col >= 0]
            out.append(LABELS[int(np.round(col.mean()))] if col.size else "vehicle")
        return tuple(out)

    def mode_branches(self, label: str):
        """Indices of the branches of a mode."""
        return [i for i, lab in enumerate(self.branch_labels()) if lab == _label(label)]

    def mode_damping(self, label: str) -> np.ndarray:
        """Per point, the smallest damping ratio of the mode's eigenvalues (by per-point label)."""
        self._need_labels()
        z = np.where(self.labels == LABELS.index(_label(label)), self.damping, np.inf)
        return z.min(axis=1)

    def mode_frequency(self, label: str) -> np.ndarray:
        """Per point, the natural frequency [rad/s] of the mode's least damped eigenvalue."""
        self._need_labels()
        z = np.where(self.labels == LABELS.index(_label(label)), self.damping, np.inf)
        k = np.argmin(z, axis=1)
        return self.natural_frequency[np.arange(len(k)), k]

    def mode_pair(self, label: str) -> Tuple[np.ndarray, np.ndarray]:
        """Per point, ``(omega_n, zeta)`` of the mode's pair (see :meth:`ModalResult.pair`):
        continuous through a split into two real poles."""
        self._need_labels()
        n = self.values.shape[0]
        wn, z = np.full(n, np.nan), np.full(n, np.nan)
        for k in range(n):
            idx = np.nonzero(self.labels[k] == LABELS.index(_label(label)))[0]
            if idx.size == 2:
                wn[k], z[k] = _pair(self.eigenvalues[k, idx[0]], self.eigenvalues[k, idx[1]])
        return wn, z

    def mode_upper(self, label: str) -> np.ndarray:
        """Per point, the mode's eigenvalue with the largest imaginary part (then real part)."""
        self._need_labels()
        out = np.empty(self.values.shape[0], dtype=complex)
        for k in range(self.values.shape[0]):
            idx = np.nonzero(self.labels[k] == LABELS.index(_label(label)))[0]
            ev = self.eigenvalues[k, idx]
            out[k] = max(ev, key=lambda z: (z.imag, z.real)) if ev.size else complex(np.nan, np.nan)
        return out


def _modal_point_bytes(n: int) -> int:
    """Bytes per point of a modal sweep of an n-state model: the core's decomposition (eigenvalues and
    eigenvectors, complex; participation factors, damping, natural and damped frequency, trailer
    share; labels) and the arrays it is returned in, each once, with the value and the status."""
    one = 16 * n + 16 * n * n + 8 * n * n + 4 * 8 * n + 4 * n
    return 2 * one + 8 + 2 * 4


def _pole_point_bytes(n: int) -> int:
    """Bytes per point of a sweep of the poles: eigenvalues (complex), damping, natural and damped
    frequency, in the core and in the arrays returned, with the value and the status."""
    one = 16 * n + 3 * 8 * n
    return 2 * one + 8 + 2 * 4


# bytes per node of a grid: the values of both variables applied, abscissa, trailer damping and critical
# speed (doubles), the status (the core's and the returned int32)
_GRID_NODE_BYTES = 3 * 8 + 2 * 4


def _name(name: str, arg: str = "name") -> str:
    if not isinstance(name, str):
        raise TypeError(f"{arg} must be a string, got {type(name).__name__}")
    return name


def _threads(threads) -> int:
    """A thread count for the core (which checks its range and names it)."""
    if isinstance(threads, (bool, np.bool_)):
        raise TypeError(f"threads must be an int, got {type(threads).__name__}")
    try:
        return operator.index(threads)
    except TypeError:
        raise TypeError(f"threads must be an int, got {type(threads).__name__}") from None


def _what(what, allowed) -> str:
    if not isinstance(what, str) or what not in allowed:
        raise ValueError(f"what = {what!r:.80} is invalid: must be one of {', '.join(map(repr, allowed))}")
    return what


#: Parts a batch is split into when it reports its progress (a report after each).
_PARTS = 100

#: A batch is "large" (worth a progress bar) from this estimated run time [s] on.
_LARGE_SECONDS = 1.0

# Rough run time [s] per point of the core's batches, to tell a large batch: a modal analysis of eq. (3)
# (eigenvectors and labels), its poles only, and a critical-speed search (a speed scan, then a bisection).
_SECONDS_MODAL = 4e-6
_SECONDS_POLES = 1.5e-6
_SECONDS_CRITICAL = 1e-3


def _in_parts(call, n: int, progress, desc: str, unit: str) -> dict:
    """The dict of arrays of a batch of ``n`` independent points, as consecutive calls ``call(lo, hi)``
    over at most ``_PARTS`` blocks, each returning the arrays of points ``[lo, hi)`` on the leading axis,
    with a progress report after each. A block's result is written into arrays of the whole batch; what
    a refused, interrupted or failed block leaves is never returned.

    The core checks every point of a call before it computes any, and names a bad one by its index in
    that call: a block refused by a ValueError is called again as ``call(0, hi)``, whose points before
    the block are valid, so that the refusal names the point by its index in the whole batch, as one
    call over every point would."""
    if n < 2:
        return _whole(call, n, progress)
    edges = np.linspace(0, n, min(n, _PARTS) + 1).round().astype(int)
    update, close, _ = progress_bar(progress, n, desc, unit)
    out: Optional[dict] = None
    try:
        for lo, hi in zip(edges[:-1].tolist(), edges[1:].tolist()):
            try:
                d = call(lo, hi)
            except ValueError:
                if lo > 0:
                    call(0, hi)  # raises the refusal with the index in the whole batch
                raise
            if out is None:
                out = {k: np.empty((n,) + np.shape(v)[1:], dtype=np.asarray(v).dtype) for k, v in d.items()}
            for k, v in d.items():
                out[k][lo:hi] = v
            update(hi - lo)
    finally:
        close()
    return out  # type: ignore[return-value]  # n >= 2: at least one block ran


def _whole(call, n: int, progress) -> dict:
    """A batch in one call ``call()`` (every point as given); a progress callable is told ``(n, n)`` when
    it ends."""
    d = call()
    if callable(progress):
        progress(n, n)
    return d


def sweep(p: Params, name: str, values, u: Optional[float] = None, *, scale_inertia: bool = False,
          model: str = "linear", tracking: Optional[bool] = None, what: str = "modes", threads: int = 0,
          progress: Progress = None) -> Sweep:
    """Modal sweep of eq. (3) (or the vehicle-only model) over one variable, in one C++ call (in
    blocks of points when an untracked sweep reports its progress).

    Parameters
    ----------
    p : Params
        The base set.
    name : str
        ``"u"`` (forward speed [m/s]), any field (``"m2"``, ``"Ct"``, ``"c"``, ...), or
        ``"b2/l2"``: the trailer CG position as a fraction of ``l2``, with ``l2`` fixed (Fig. 5).
    values : array_like (n,)
        The values, SI.
    u : float, optional
        The fixed speed [m/s]; required unless ``name == "u"``.
    scale_inertia : bool, keyword-only
        With ``name="m2"``: scale ``Iz2`` in proportion to the mass (Fig. 4).
    model : {"linear", "bicycle"}, keyword-only
    tracking : bool or None, keyword-only
        Order each point's eigenvalues to continue the branches (eigenvector continuity). None:
        True for ``what="modes"``, False for ``what="poles"`` (which has no eigenvectors to track by).
    what : {"modes", "poles"}, keyword-only
        ``"modes"``: the full modal analysis (eigenvectors, participation factors, labels).
        ``"poles"``: the eigenvalues with their damping and frequencies only, each point in
        :func:`modal`'s order (the same poles as ``what="modes", tracking=False``); much cheaper.
        ``trailer_share`` and ``labels`` are None then.
    threads : int, keyword-only
        Threads for the points (0: one per core); the result is the same for any count.
    progress : None, bool or callable, keyword-only
        None/True: a tqdm bar when tqdm is installed and the sweep is long (about a second or more);
        False: none; a callable: called as ``progress(done, total)`` in points. An untracked sweep
        reporting its progress runs in blocks of points (at most 100), with the same result bit for
        bit; a tracked one (each point continues the branches of the points before it) runs in one
        call, reported once at its end as ``(total, total)``.

    Returns
    -------
    Sweep

    Raises
    ------
    ValueError
        For an unknown name.
    ParameterError
        For a value that makes an invalid set: the message names the index, the field and the
        bound; ``field``, ``value`` and ``bound`` are those of the parameter it breaks.
    TypeError
        For a ``progress`` that is not None, a bool or a callable.
    """
    return _sweep(p, _name(name), values, u, scale_inertia, model, tracking, "values", what, threads, progress)


def _sweep(p: Params, name: str, values, u, scale_inertia, model, tracking, values_name: str, what: str = "modes",
           threads: int = 0, progress: Progress = False) -> Sweep:
    """:func:`sweep`, whose errors call the values ``values_name``."""
    check_progress(progress)
    if name == "u":
        uu = _core.MIN_SPEED if u is None else _check_speed(u)  # replaced by each value
    else:
        if u is None:
            raise TypeError("u (the fixed forward speed [m/s]) is required unless name == 'u'")
        uu = _check_speed(u)
    if not isinstance(model, str) or model not in ("linear", "bicycle"):
        raise ValueError(f"model = {model!r} is invalid: must be 'linear' or 'bicycle'")
    what = _what(what, ("modes", "poles"))
    nt = _threads(threads)
    track = (what == "modes") if tracking is None else _flag(tracking, "tracking")
    if track and what == "poles":
        raise ValueError("tracking = True is invalid with what = 'poles': tracking follows the eigenvectors, "
                         "which only what = 'modes' computes")
    vals = _float_array(values, values_name)
    n_states = 4 if model == "linear" else 2
    _check_memory(vals.size * (_modal_point_bytes(n_states) if what == "modes" else _pole_point_bytes(n_states)),
                  values_name, vals.size, "points of a modal sweep")
    pp, scale = _params(p), _flag(scale_inertia, "scale_inertia")
    if what == "poles":
        def call(lo=None, hi=None):
            v = vals if lo is None else vals[lo:hi]
            return _core.pole_sweep(pp, uu, name, v, scale, model, nt, values_name=values_name)
    else:
        def call(lo=None, hi=None):
            v = vals if lo is None else vals[lo:hi]
            return _core.modal_sweep(pp, uu, name, v, scale, model, track, threads=nt, values_name=values_name)
    large = vals.size * (_SECONDS_MODAL if what == "modes" else _SECONDS_POLES) >= _LARGE_SECONDS
    # tracking continues each point's branches from the points before it: a tracked sweep is one call
    if not track and vals.ndim == 1 and wants_parts(progress, large):
        d = _in_parts(call, vals.size, progress, "sweep", "point")
    else:
        d = _whole(call, vals.size, progress)
    share, labels = (None, None) if what == "poles" else (d["trailer_share"], d["label"])
    return Sweep(name=name, values=np.array(vals, dtype=float), u=None if name == "u" else uu,
                 eigenvalues=d["eigenvalues"], damping=d["damping"], natural_frequency=d["natural_frequency"],
                 damped_frequency=d["damped_frequency"], trailer_share=share, labels=labels,
                 status=d["status"], model=model)


def speed_sweep(p: Params, speeds, *, model: str = "linear") -> Sweep:
    """Root locus over forward speed ``speeds`` [m/s] (Fig. 2): :func:`sweep` with ``name="u"``."""
    # the shape and every speed's bound are checked by the core, which names them speeds[i]
    return _sweep(p, "u", _float_array(speeds, "speeds"), None, False, model, True, "speeds")


@dataclass(frozen=True)
class GridResult:
    """A two-variable stability map; arrays of shape (len(values1), len(values2)).

    Attributes
    ----------
    abscissa : ndarray
        Largest real part of the eigenvalues of eq. (3) [1/s] (< 0 stable).
    zeta_trailer : ndarray or None
        Trailer-mode damping ratio (None for ``what="abscissa"``).
    critical_speed : ndarray or None
        Critical speed [m/s] (inf when stable up to ``u_max``), if asked for.
    """

    name1: str
    values1: np.ndarray
    name2: str
    values2: np.ndarray
    u: float
    abscissa: np.ndarray
    zeta_trailer: Optional[np.ndarray]
    critical_speed: Optional[np.ndarray]
    status: np.ndarray


def grid(p: Params, name1: str, values1, name2: str, values2, u: float, *, scale_inertia1: bool = False,
         scale_inertia2: bool = False, critical: bool = False, u_max: float = 100.0, what: str = "modes",
         threads: int = 0, progress: Progress = None) -> GridResult:
    """Stability map of eq. (3) over two variables (e.g. trailer mass x CG position), in one C++ call
    (in blocks of rows when it reports its progress).

    Parameters are as in :func:`sweep`; ``critical=True`` also finds the critical speed up to
    ``u_max`` [m/s] at every node (the speed ``u`` is then used only for the other maps).
    ``what="abscissa"`` computes the eigenvalues only (no eigenvectors, so no trailer damping:
    ``zeta_trailer`` is None), the same abscissa as ``what="modes"``; ``threads`` runs the nodes on
    that many threads (0: one per core; ``what="abscissa"`` only, the full map runs on one), with
    the same result for any count. With ``what="abscissa"`` the critical speed comes from
    :func:`stability_limit`'s search with the Hurwitz test of the characteristic polynomial at
    each speed (the eigenvalue test within its rounding bound of the boundary): the same speed to
    the bisection's relative width of 1e-10, about 80 times faster.

    ``progress`` (keyword-only): None/True, a tqdm bar when tqdm is installed and the map is long
    (about a second or more: a critical-speed map of a thousand nodes or more); False, none; a callable,
    called as ``progress(done, total)`` in rows of ``values1``; anything else is a TypeError. A map
    reporting its progress runs in blocks of rows (at most 100), with the same result bit for bit;
    its nodes are all checked before the first block runs.
    """
    check_progress(progress)
    uu = _check_speed(u)
    v1, v2 = _float_array(values1, "values1"), _float_array(values2, "values2")
    _check_memory(v1.size * v2.size * _GRID_NODE_BYTES, "values1, values2", v1.size * v2.size,
                  f"nodes of a grid ({v1.size} x {v2.size})")
    what = _what(what, ("modes", "abscissa"))
    nt = _threads(threads)
    args = (_params(p), uu, _name(name1, "name1"), v1, _flag(scale_inertia1, "scale_inertia1"), _name(name2, "name2"),
            v2, _flag(scale_inertia2, "scale_inertia2"), _flag(critical, "critical"), _u_max(u_max))

    def call(lo=None, hi=None):
        a = args if lo is None else args[:3] + (v1[lo:hi],) + args[4:]
        return _core.grid_sweep(*a) if what == "modes" else _core.abscissa_grid(*a, nt)

    per_node = _SECONDS_CRITICAL if args[8] else (_SECONDS_MODAL if what == "modes" else _SECONDS_POLES)
    if v1.ndim == 1 and wants_parts(progress, v1.size * v2.size * per_node >= _LARGE_SECONDS):
        if args[8] and v1.size > 1 and math.isfinite(args[9]) and args[9] >= _core.MIN_SPEED:
            # every node checked at once, before the long blocks (a map of the poles only costs about
            # 1/500 of the critical speeds): a bad node is refused at once, named as in one call
            _core.abscissa_grid(*args[:8], False, args[9], nt)
        d = _in_parts(call, v1.size, progress, "grid", "row")
    else:
        d = _whole(call, v1.size, progress)
    return GridResult(name1=name1, values1=np.array(v1, dtype=float), name2=name2,
                      values2=np.array(v2, dtype=float), u=uu, abscissa=d["abscissa"],
                      zeta_trailer=d.get("zeta_trailer"), critical_speed=d.get("critical_speed"), status=d["status"])


# ----------------------------------------------------------------------------- critical speed
@dataclass(frozen=True)
class StabilityLimit:
    """Where eq. (3) loses stability as the speed rises.

    Attributes
    ----------
    speed : float
        Critical speed [m/s]; ``math.inf`` when stable up to ``u_max``.
    kind : str or None
        ``"snaking"`` (a complex pair crosses the imaginary axis), ``"divergence"`` (a real pole
        crosses zero), None when stable.
    frequency_hz : float
        The snaking frequency ``|Im lambda| / 2 pi`` [Hz] at the crossing (0 for divergence,
        NaN when stable).
    eigenvalue : complex
        The crossing eigenvalue (NaN when stable).
    u_max : float
        The highest speed searched [m/s].
    """

    speed: float
    kind: Optional[str]
    frequency_hz: float
    eigenvalue: complex
    u_max: float

    @property
    def stable(self) -> bool:
        """True when eq. (3) is stable over the whole searched range."""
        return self.kind is None


def _u_max(u_max) -> float:
    return _real(u_max, "u_max", "m/s")


def stability_limit(p: Params, u_max: float = 100.0) -> StabilityLimit:
    """The lowest forward speed at which the linear model (3) loses stability, and how.

    The spectral abscissa of ``A(u)`` is bracketed on a uniform grid of 600 intervals over
    ``[MIN_SPEED, u_max]`` and the crossing bisected to a relative width of 1e-10 (the issue
    asks for 1e-6), all in C++. An instability narrower than one grid interval
    (``u_max / 600``) could be missed.

    Parameters
    ----------
    p : Params
    u_max : float
        Highest speed searched [m/s].

    Returns
    -------
    StabilityLimit
    """
    u_max = _u_max(u_max)
    d = _core.stability_limit(_params(p), u_max)
    if not d["found"]:
        return StabilityLimit(math.inf, None, math.nan, complex(math.nan, math.nan), u_max)
    return StabilityLimit(d["speed"], "snaking" if d["oscillatory"] else "divergence", d["frequency_hz"],
                          complex(d["eigenvalue"]), u_max)


def critical_speed(p: Params, u_max: float = 100.0) -> float:
    """Critical speed [m/s] of the linear model (3): see :func:`stability_limit`.

    Returns ``math.inf`` when the combination is stable up to ``u_max``.
    """
    return stability_limit(p, u_max).speed


def trailer_damping(p: Params, u: float) -> float:
    """Damping ratio of the trailer mode of eq. (3) at speed ``u`` [m/s] (its least damped eigenvalue)."""
    return _core.trailer_damping(_params(p), _check_speed(u))
