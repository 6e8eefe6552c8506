"""Gain schedules over speed: designs of one scheme on a speed grid, interpolated linearly."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Tuple

import numpy as np

from .. import _core
from .._errors import ParameterError
from .._model import _float_array
from .._params import Params
from .._progress import Progress, check_progress, progress_bar
from .design import Design, _finite, _scheme, default_weights, design

if TYPE_CHECKING:
    from .controller import Controller

__all__ = ["GainSchedule", "design_schedule", "fixed_schedule"]


def _speeds(speeds) -> np.ndarray:
    """A schedule's speeds [m/s] as a new 1-D float array, checked by the core (MAX_SCHEDULE, MIN_SPEED)."""
    sp = np.array(_float_array(speeds, "speeds"), dtype=float).reshape(-1)
    _core.check_schedule_speeds(sp)
    return sp


# ----------------------------------------------------------------------------- gain schedule
@dataclass(frozen=True, eq=False)
class GainSchedule:
    """Designs of one scheme over a grid of speeds, interpolated linearly in ``u``.

    Attributes
    ----------
    scheme : str
    speeds : ndarray (n,)
        Design speeds [m/s], increasing.
    Kx : ndarray (n, 4)
    Kref : ndarray (n, 2)
    Kff : ndarray (n,)
    designs : tuple of Design
    """

    scheme: str
    speeds: np.ndarray
    Kx: np.ndarray
    Kref: np.ndarray
    Kff: np.ndarray
    designs: Tuple[Design, ...] = field(repr=False)

    def gains(self, u: float) -> Tuple[np.ndarray, np.ndarray, float]:
        """``(K_x, K_ref, K_ff)`` interpolated at ``u`` (held at the ends)."""
        u = _finite(u, "u", "m/s")
        Kx = np.array([np.interp(u, self.speeds, self.Kx[:, j]) for j in range(4)])
        Kr = np.array([np.interp(u, self.speeds, self.Kref[:, j]) for j in range(2)])
        return Kx, Kr, float(np.interp(u, self.speeds, self.Kff))

    def save(self, path) -> None:
        """Write the schedule as JSON (speeds in m/s, gains in SI; see :meth:`load`)."""
        data = {"format": "hitchdyn-gain-schedule", "version": 1, "scheme": self.scheme,
                "units": {"speeds": "m/s", "Kx": "rad per [m/s, rad/s, rad/s, rad]", "Kref": "rad per [m/s, rad/s]",
                          "Kff": "rad/rad"},
                "speeds": [float(v) for v in self.speeds], "Kx": [[float(v) for v in r] for r in self.Kx],
                "Kref": [[float(v) for v in r] for r in self.Kref], "Kff": [float(v) for v in self.Kff]}
        Path(path).write_text(json.dumps(data, indent=1) + "\n", encoding="utf-8")

    @classmethod
    def load(cls, path) -> "GainSchedule":
        """Read a schedule written by :meth:`save` (its designs are not stored: ``designs`` is empty)."""
        try:
            data = json.loads(Path(path).read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
            raise ParameterError(f"path = {path}: not a readable gain-schedule JSON file ({e})", field="path", value=str(path),
                                 bound="a file written by GainSchedule.save") from None
        if not isinstance(data, dict) or data.get("format") != "hitchdyn-gain-schedule":
            raise ParameterError(f"path = {path}: not a hitchdyn gain schedule (no \"format\": \"hitchdyn-gain-schedule\")",
                                 field="format", value=None, bound="hitchdyn-gain-schedule")
        try:
            sp = _speeds(data["speeds"])
            Kx = np.asarray(data["Kx"], dtype=float).reshape(sp.size, 4)
            Kref = np.asarray(data["Kref"], dtype=float).reshape(sp.size, 2)
            Kff = np.asarray(data["Kff"], dtype=float).reshape(sp.size)
            scheme = _scheme(data["scheme"])
        except KeyError as e:
            raise ParameterError(f"path = {path}: the gain schedule has no field {e}", field="path", value=str(path),
                                 bound="speeds (n,), Kx (n, 4), Kref (n, 2), Kff (n,), scheme") from None
        except (TypeError, ValueError):
            raise ParameterError(f"path = {path}: the gain schedule's speeds (n,), Kx (n, 4), Kref (n, 2) and Kff (n,) "
                                 "must be numbers of matching sizes, speeds valid and the scheme one of the schemes",
                                 field="path", value=str(path), bound="speeds (n,), Kx (n, 4), Kref (n, 2), Kff (n,)") from None
        if not (np.all(np.isfinite(Kx)) and np.all(np.isfinite(Kref)) and np.all(np.isfinite(Kff))):
            raise ParameterError(f"path = {path}: the gains must be finite", field="gains", value=None, bound="finite")
        return cls(scheme=scheme, speeds=sp, Kx=Kx, Kref=Kref, Kff=Kff, designs=())

    def to_c_header(self, path, name: str = "hd_schedule", Ts: float = 1e-3, max_angle: float = _core.ACTUATOR_MAX_ANGLE,
                    max_rate: float = _core.ACTUATOR_MAX_RATE) -> None:
        """Write a C header with the schedule as an ``hd_gain_point[]`` table and its controller limits.

        The header defines ``static const hd_gain_point <name>[]``, ``<NAME>_N`` (the number of points)
        and ``static const hd_controller_limits <name>_limits`` (``Ts`` [s], ``max_angle`` [rad],
        ``max_rate`` [rad/s]), for ``hd_controller_init(&c, &p, <name>, <NAME>_N, &<name>_limits, &check)``.
        Numbers are written with 17 significant digits, so they read back bit for bit.
        """
        if not (isinstance(name, str) and name.isidentifier() and name.isascii()):
            raise ParameterError(f"name = {name!r} is invalid: must be a C identifier", field="name", value=name,
                                 bound="a C identifier")
        lim = [_finite(v, k, u) for v, k, u in ((Ts, "Ts", "s"), (max_angle, "max_angle", "rad"),
                                                 (max_rate, "max_rate", "rad/s"))]
        g = "%.17g"
        guard = name.upper() + "_H"
        rows = []
        for i in range(self.speeds.size):
            kx = ", ".join(g % v for v in self.Kx[i])
            kr = ", ".join(g % v for v in self.Kref[i])
            rows.append(f"  {{{g % self.speeds[i]}, {{{kx}}}, {{{kr}}}, {g % self.Kff[i]}}},")
        text = "\n".join([
            f"/* A {self.scheme!r} gain schedule of hitchdyn, {self.speeds.size} speeds from "
            f"{self.speeds[0] * 3.6:.4g} to {self.speeds[-1] * 3.6:.4g} km/h.",
            " * Fields of hd_gain_point: u [m/s], Kx on [v, r, phi, theta], Kref on [v_d, r_d], Kff [rad/rad]. */",
            f"#ifndef {guard}", f"#define {guard}", "", "#include <hitchdyn/hitchdyn_c.h>", "",
            f"#define {name.upper()}_N {self.speeds.size}", "",
            f"static const hd_gain_point {name}[{name.upper()}_N] = {{", *rows, "};", "",
            "/* Ts [s], max_angle [rad], max_rate [rad/s] */",
            f"static const hd_controller_limits {name}_limits = {{{g % lim[0]}, {g % lim[1]}, {g % lim[2]}}};", "",
            f"#endif /* {guard} */", ""])
        Path(path).write_text(text, encoding="ascii")

    def controller(self, p: Params, Ts: float = 1e-3, max_angle: float = _core.ACTUATOR_MAX_ANGLE, max_rate: float = _core.ACTUATOR_MAX_RATE) -> "Controller":
        """The real-time controller for this schedule (see :class:`Controller`)."""
        from .controller import Controller

        return Controller(p, self, Ts=Ts, max_angle=max_angle, max_rate=max_rate)


def design_schedule(p: Params, speeds, scheme: str = "full", weights=None, rho=None, limits=None, *,
                    progress: Progress = None) -> GainSchedule:
    """Design ``scheme`` at every speed of ``speeds`` [m/s] (increasing; at most ``MAX_SCHEDULE``).

    The structured schemes are warm-started from the previous speed's gain. Weights default to
    :func:`default_weights` of ``limits`` (one set for the whole schedule).

    Parameters
    ----------
    p : Params
    speeds : array_like (n,)
        Design speeds [m/s], increasing.
    scheme : str
        One of :data:`SCHEMES`.
    weights, rho : optional
        The LQR weights and the steer weight; default :func:`default_weights` of ``limits``.
    limits : str or Limits, optional
        The limit set the default weights are tuned to.
    progress : None, bool or callable, keyword-only
        None/True: a tqdm bar when tqdm is installed (shown once the design takes over half a
        second); False: none; a callable: called as ``progress(done, total)`` in speeds after each
        speed's design. The schedule is the same whatever its value.

    Returns
    -------
    GainSchedule

    Raises
    ------
    TypeError
        For a ``progress`` that is not None, a bool or a callable.
    """
    check_progress(progress)
    _scheme(scheme)
    sp = _speeds(speeds)
    if weights is None or rho is None:
        dw, dr = default_weights(limits)
        weights = dw if weights is None else weights
        rho = dr if rho is None else rho
    ds = []
    K0 = None
    update, close, _ = progress_bar(progress, sp.size, f"design_schedule ({scheme})", "speed")
    try:
        for u in sp:
            d = design(p, float(u), scheme, weights, rho, K0=K0)
            ds.append(d)
            K0 = d.K_dev
            update(1)
    finally:
        close()
    return GainSchedule(scheme=scheme, speeds=sp, Kx=np.array([d.Kx for d in ds]), Kref=np.array([d.Kref for d in ds]),
                        Kff=np.array([d.Kff for d in ds]), designs=tuple(ds))


def fixed_schedule(d: Design, speeds) -> GainSchedule:
    """A 'schedule' that holds the gains of one design at every speed (for gains fixed at one design)."""
    if not isinstance(d, Design):
        raise TypeError(f"d must be a Design, got {type(d).__name__}")
    sp = _speeds(speeds)
    n = sp.size
    return GainSchedule(scheme=d.scheme, speeds=sp, Kx=np.tile(d.Kx, (n, 1)), Kref=np.tile(d.Kref, (n, 1)),
                        Kff=np.full(n, d.Kff), designs=(d,) * n)
