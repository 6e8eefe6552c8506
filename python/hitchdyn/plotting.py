"""Plots of hitchdyn results (matplotlib, the optional extra ``hitchdyn[plot]``).

Every function takes ``ax=None`` (a new figure is made when it is None) and returns a
:class:`ResultPlot` with ``.figure``, ``.axes`` and ``.lines``, as python-control's ``ControlPlot``. Quantities are SI inside; km/h and degrees appear only on the axes and in
labels, and are named so there.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional, Sequence

import numpy as np

from .analysis import LABELS, EquilibriumMap, FrequencyResponse, GridResult, Sweep

_COLORS = {"vehicle": "tab:blue", "trailer": "tab:red"}


@dataclass
class ResultPlot:
    """What a result's ``.plot()`` returns, in the manner of python-control's ``ControlPlot``.

    Attributes
    ----------
    figure : matplotlib.figure.Figure
    axes : ndarray of matplotlib.axes.Axes
        One per plotted signal, top to bottom.
    lines : list of matplotlib artists
        The lines drawn, in the order of ``axes``.
    """

    figure: Any
    axes: np.ndarray
    lines: List[Any] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.lines)

    def __getitem__(self, i):
        """Indexing gives the artists in ``lines`` (what the plot functions returned before)."""
        return self.lines[i]


def _result(axes, arts) -> ResultPlot:
    axes = np.atleast_1d(np.asarray(axes, dtype=object))
    return ResultPlot(figure=axes.flat[0].figure, axes=axes, lines=list(arts))


def _axes(ax):
    import matplotlib.pyplot as plt

    if ax is None:
        _, ax = plt.subplots(figsize=(6.4, 4.4), layout="constrained")
    return ax


def _value_text(name: str, v: float) -> str:
    if name == "u":
        return f"{v * 3.6:.0f} km/h"
    if name == "b2/l2":
        return f"{100 * v:.0f} %"
    return f"{v:g}"


def root_locus(sw: Sweep, ax=None, *, mark: Optional[Sequence[float]] = None, label: str = "",
               style: str = "-", upper_only: bool = False):
    """Root locus of a :class:`~hitchdyn.analysis.Sweep`: one line per tracked branch, coloured by
    mode (vehicle blue, trailer red), with the sweep variable marked at the values ``mark``.

    Returns
    -------
    ResultPlot
        ``.figure``, ``.axes`` (the one axes) and ``.lines`` (the lines, markers and labels drawn).
        The labels are placed so that no two overprint (placed again on the final layout when the
        study saves the figure).
    """
    from ._figstyle import place_labels, point_label

    ax = _axes(ax)
    arts = []
    names = sw.branch_labels()
    seen = set()
    for i in range(sw.eigenvalues.shape[1]):
        ev = sw.eigenvalues[:, i]
        if upper_only and np.nanmean(ev.imag) < 0:
            continue
        mode = names[i]
        tag = f"{label}{mode} mode" if (label, mode) not in seen else None
        seen.add((label, mode))
        (ln,) = ax.plot(ev.real, ev.imag, style, color=_COLORS[mode], lw=1.6, label=tag)
        arts.append(ln)
    if mark is not None:
        for v in mark:
            k = int(np.argmin(np.abs(sw.values - v)))
            for i in range(sw.eigenvalues.shape[1]):
                z = sw.eigenvalues[k, i]
                if upper_only and z.imag < 0:
                    continue
                arts.append(ax.plot(z.real, z.imag, "o", ms=4, color="k")[0])
                if z.imag >= 0:
                    arts.append(point_label(ax, _value_text(sw.name, sw.values[k]), (z.real, z.imag)))
    ax.axvline(0.0, color="0.5", lw=0.8)
    ax.axhline(0.0, color="0.5", lw=0.8)
    ax.set_xlabel("real part [1/s]")
    ax.set_ylabel("imaginary part [rad/s]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best")
    place_labels(ax.figure, [a for a in arts if a in ax.texts])
    return _result(ax, arts)


def stability_map(g: GridResult, ax=None, *, quantity: str = "zeta_trailer"):
    """Contour map of a :class:`~hitchdyn.analysis.GridResult`: ``"zeta_trailer"`` (trailer-mode
    damping ratio, with the stability boundary zeta = 0 in black) or ``"critical_speed"`` [km/h]."""
    ax = _axes(ax)
    X, Y = np.meshgrid(g.values2, g.values1)
    if quantity == "zeta_trailer":
        Z, lab = g.zeta_trailer, "trailer-mode damping ratio [-]"
    elif quantity == "critical_speed":
        if g.critical_speed is None:
            raise ValueError("quantity = 'critical_speed' needs grid(..., critical=True)")
        Z, lab = np.where(np.isfinite(g.critical_speed), g.critical_speed * 3.6, np.nan), "critical speed [km/h]"
    else:
        raise ValueError(f"quantity = {quantity!r} is invalid: must be 'zeta_trailer' or 'critical_speed'")
    cs = ax.contourf(X, Y, Z, levels=12, cmap="viridis")
    arts = [cs]
    cb = ax.figure.colorbar(cs, ax=ax)
    cb.set_label(lab)
    if quantity == "zeta_trailer" and np.nanmin(Z) < 0 < np.nanmax(Z):
        arts.append(ax.contour(X, Y, Z, levels=[0.0], colors="k", linewidths=1.5))
    ax.set_xlabel(_axis_name(g.name2))
    ax.set_ylabel(_axis_name(g.name1))
    return _result(ax, arts)


def _axis_name(name: str) -> str:
    units = {"u": "u [m/s]", "b2/l2": "b2/l2 [-]", "m2": "m2 [kg]", "m1": "m1 [kg]", "Iz1": "Iz1 [kg m^2]",
             "Iz2": "Iz2 [kg m^2]", "Cf": "Cf [N/rad]", "Cr": "Cr [N/rad]", "Ct": "Ct [N/rad]"}
    return units.get(name, f"{name} [m]")


def equilibrium_plot(xvals, eq: EquilibriumMap, ax=None, *, xlabel: str = "front steer [deg]",
                     xscale: float = 180.0 / np.pi, physical: bool = False):
    """Steady sideslip angle, yaw rate and hitch angle [deg, deg/s] against ``xvals`` (scaled by
    ``xscale`` for the axis), with points outside the linear-tyre bounds marked by crosses.

    With ``physical=True`` the axes show the part of the branch within the linear-tyre bounds
    (``hitchdyn.analysis`` ``LINEAR_TYRE_SLIP``, ``LINEAR_TYRE_AY``): the limits are set from it, a dashed
    line marks where the branch leaves the range, and the legend says how many points lie past it (they
    are drawn, outside the axes). ``xvals`` must then be ascending from a point within the bounds.

    Returns
    -------
    ResultPlot
    """
    from ._equilibria import LINEAR_TYRE_AY, LINEAR_TYRE_SLIP, _linear_tyre_exit

    ax = _axes(ax)
    x = np.asarray(xvals, dtype=float) * xscale
    u = eq.u
    beta = np.degrees(np.arctan2(eq.x[:, 0], u))
    ys = (("tab:green", "sideslip angle [deg]", beta), ("tab:blue", "yaw rate [deg/s]", np.degrees(eq.x[:, 1])),
          ("tab:red", "hitch angle [deg]", np.degrees(eq.x[:, 3])))
    arts = [ax.plot(x, yy, "-", color=col, label=lab)[0] for col, lab, yy in ys]
    bad = eq.ok & ~eq.linear_tyres
    bound = (f"|alpha| > {np.degrees(LINEAR_TYRE_SLIP):g} deg or |ay| > {LINEAR_TYRE_AY / 9.81:g} g")
    if np.any(bad):
        for col, _, yy in ys:
            arts.append(ax.plot(x[bad], yy[bad], "x", color=col, ms=5)[0])
        arts[-1].set_label(f"beyond linear tyres ({bound})")
    ax.axhline(0.0, color="0.5", lw=0.8)
    if physical:
        xb = _linear_tyre_exit(x, eq)
        if np.isfinite(xb):
            phys = eq.linear_tyres
            yb = [float(np.interp(xb, x[eq.ok], yy[eq.ok])) for _, _, yy in ys]
            lo = min(min(float(np.min(yy[phys])) for _, _, yy in ys), min(yb))
            hi = max(max(float(np.max(yy[phys])) for _, _, yy in ys), max(yb))
            pad_y = 0.06 * (hi - lo) if hi > lo else 1.0
            pad_x = 0.03 * (xb - x[0])
            ax.set_xlim(x[0] - pad_x, xb + pad_x)
            ax.set_ylim(lo - pad_y, hi + pad_y)
            arts.append(ax.axvline(xb, color="k", ls="--", lw=1.0,
                                   label=f"linear-tyre bound reached:\n{xlabel} = {xb:.3g}"))
            n_out = int(np.sum(bad & (x > xb + pad_x)))
            arts[-2].set_label(f"past the bound ({bound}):\n{int(bad.sum())} of {int(eq.ok.sum())} points, "
                               f"to {x[eq.ok][-1]:.3g}; {n_out} of them outside the axes")
    ax.set_xlabel(xlabel)
    ax.set_ylabel("steady state [deg], [deg/s]")
    ax.grid(True, alpha=0.3)
    ax.legend()
    return _result(ax, arts)


def bode_plot(responses: Sequence[FrequencyResponse], output: str, ax=None, *, labels: Sequence[str] = (),
              axes=None):
    """Bode magnitude [dB] and phase [deg] of ``output`` for several responses, frequency in Hz.

    ``ax`` is the pair (magnitude axes, phase axes), a new figure when None. ``axes=`` is the former
    name of ``ax`` (deprecated).

    Returns
    -------
    ResultPlot
        ``.axes`` is the pair.
    """
    import matplotlib.pyplot as plt

    if axes is not None:
        import warnings

        if ax is not None:
            raise TypeError("bode_plot: give ax= or its deprecated name axes=, not both")
        warnings.warn("bode_plot(axes=...) is deprecated: use ax=", DeprecationWarning, stacklevel=2)
        ax = axes
    if ax is None:
        _, ax = plt.subplots(2, 1, sharex=True, figsize=(6.4, 5.0), layout="constrained")
    pair = list(np.ravel(np.asarray(ax, dtype=object)))
    if len(pair) != 2:
        raise ValueError(f"ax must be a pair (magnitude axes, phase axes), got {len(pair)} axes")
    am, ap = pair
    arts = []
    for k, fr in enumerate(responses):
        lab = labels[k] if k < len(labels) else None
        f = fr.omega / (2 * np.pi)
        arts.append(am.semilogx(f, fr.magnitude_db(output), label=lab)[0])
        arts.append(ap.semilogx(f, fr.phase_deg(output), label=lab)[0])
    am.set_ylabel(f"|{output}/{responses[0].input}| [dB]")
    ap.set_ylabel("phase [deg]")
    ap.set_xlabel("frequency [Hz]")
    for a in (am, ap):
        a.grid(True, which="both", alpha=0.3)
    if labels:
        am.legend()
    return _result([am, ap], arts)


def time_response(t, series: Dict[str, np.ndarray], ax=None, *, ylabel: str = "", styles: Sequence[str] = ()):
    """Time histories ``series`` (label -> values, already in the units of ``ylabel``) against t [s]."""
    ax = _axes(ax)
    arts = []
    for k, (lab, y) in enumerate(series.items()):
        st = styles[k] if k < len(styles) else "-"
        arts.append(ax.plot(t, y, st, label=lab)[0])
    ax.set_xlabel("time [s]")
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    ax.legend()
    return _result(ax, arts)


def trajectory(results, ax=None, *, labels: Sequence[str] = ()):
    """Ground paths [m] of the vehicle CG (solid) and trailer CG (dashed) of one or more
    :class:`~hitchdyn.SimResult`."""
    ax = _axes(ax)
    arts = []
    for k, r in enumerate(results):
        lab = labels[k] if k < len(labels) else f"run {k}"
        (l1,) = ax.plot(r.pose[:, 0], r.pose[:, 1], "-", label=f"{lab}: vehicle")
        (l2,) = ax.plot(r.trailer_pose[:, 0], r.trailer_pose[:, 1], "--", color=l1.get_color(), label=f"{lab}: trailer")
        arts += [l1, l2]
    ax.set_xlabel("X [m]")
    ax.set_ylabel("Y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend()
    return _result(ax, arts)


__all__ = ["LABELS", "ResultPlot", "bode_plot", "equilibrium_plot", "root_locus", "stability_map", "time_response", "trajectory"]
