"""The study's figures: one style for all of them, speed labels that do not overprint (Figs. 2, 12, 13),
the zoom of Figs. 12 and 13 on the trailer mode, and the axes of Figs. 6-8 on the linear-tyre range.

The whole study (with its control, estimation and a two-trailer robustness part) runs once per session
(conftest's ``full_study``); every figure it saves is kept (``Figure.savefig`` is wrapped) and checked
as drawn by the Agg renderer."""

from __future__ import annotations

import math

import numpy as np
import pytest

import hitchdyn
from hitchdyn import analysis as an

matplotlib = pytest.importorskip("matplotlib")
matplotlib.use("Agg")
from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402
from matplotlib.layout_engine import ConstrainedLayoutEngine  # noqa: E402
from matplotlib.text import Text  # noqa: E402

from hitchdyn import _figstyle  # noqa: E402


@pytest.fixture(scope="module")
def figures(full_study):
    saved = full_study.saved
    pngs = sorted(f.name for f in full_study.out.glob("*.png"))
    assert sorted(saved) == pngs
    for fig, _ in saved.values():  # closed by the study: drawn again on an Agg canvas of its own
        FigureCanvasAgg(fig)
    return saved


def _boxes(fig, texts):
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    return [Text.get_window_extent(t, r) for t in texts]


def _labels(ax):
    """The drawn point labels of ``ax`` (their point inside the axes)."""
    x0, x1 = sorted(ax.get_xlim())
    y0, y1 = sorted(ax.get_ylim())
    return [t for t in ax.texts if t.get_gid() == _figstyle.LABEL_GID and x0 <= t.xy[0] <= x1 and y0 <= t.xy[1] <= y1]


def _no_overlap(fig, ax, texts):
    boxes = _boxes(fig, texts)
    inside = ax.get_window_extent(fig.canvas.get_renderer())
    for i, a in enumerate(boxes):
        assert inside.x0 <= a.x0 and a.x1 <= inside.x1 and inside.y0 <= a.y0 and a.y1 <= inside.y1, texts[i].get_text()
        for j in range(i):
            b = boxes[j]
            assert not a.overlaps(b), f"labels {texts[i].get_text()!r} and {texts[j].get_text()!r} overlap"


# ------------------------------------------------------------------------------------------ style
def _is_colorbar(ax) -> bool:
    return ax.get_label() == "<colorbar>"


def test_every_study_figure_has_the_shared_style(figures):
    S = _figstyle.STYLE
    names = set(figures)
    for must in ("fig2_root_locus_speed.png", "fig6_equilibria_steer.png", "fig8_poles_equilibria.png",
                 "fig11_control_time_response.png", "fig12_poles_vehicle_feedback.png", "fig_tradeoff.png",
                 "fig_robustness.png", "map_trailer_loading.png"):
        assert must in names
    for name, (fig, dpi) in figures.items():
        assert dpi == _figstyle.DPI, name
        assert isinstance(fig.get_layout_engine(), ConstrainedLayoutEngine), name
        if fig._suptitle is not None:
            assert fig._suptitle.get_fontsize() == S["figure.titlesize"], name
        for ax in fig.axes:
            if _is_colorbar(ax):
                continue
            grid = [g.get_visible() for g in ax.get_xgridlines() + ax.get_ygridlines()]
            assert grid and all(grid), f"{name}: an axes without the grid"
            assert ax.title.get_fontsize() == S["axes.titlesize"], name
            assert ax.xaxis.label.get_fontsize() == S["axes.labelsize"], name
            assert ax.yaxis.label.get_fontsize() == S["axes.labelsize"], name
            for t in ax.get_xticklabels() + ax.get_yticklabels():
                assert t.get_fontsize() == S["xtick.labelsize"], name
            leg = ax.get_legend()
            if leg is not None:
                for t in leg.get_texts():
                    assert t.get_fontsize() == S["legend.fontsize"], (name, t.get_text())
            for t in ax.texts:
                assert t.get_fontsize() in (_figstyle.LABEL_SIZE, S["font.size"]), (name, t.get_text())


# ------------------------------------------------------------------------------------------ Fig. 2
def test_fig2_speed_labels_exist_and_do_not_overlap(figures):
    fig, _ = figures["fig2_root_locus_speed.png"]
    ax = fig.axes[0]
    labels = _labels(ax)
    texts = sorted(t.get_text() for t in labels)
    # the vehicle and the trailer pair (upper poles) at each marked speed
    assert texts == sorted(f"{v} km/h" for v in (40, 80, 120, 160) for _ in range(2))
    _no_overlap(fig, ax, labels)


# ------------------------------------------------------------------------------------------ Figs. 12, 13
def _setup():
    from hitchdyn import _control_study as cs

    return cs.make_setup(hitchdyn.nominal(), "default", hitch_rate=True)


def _closed_loop(p, schedule, u):
    from hitchdyn.control.stability import loop_gain

    A, B = hitchdyn.linear_model(p, u)
    K = loop_gain(schedule, u)[0] if schedule is not None else np.zeros(4)
    return A - np.outer(B[:, 1], K)


CASES = {"fig12_poles_vehicle_feedback.png": (("vehicle",), np.arange(50.0, 121.0, 10.0)),
         "fig13_poles_trailer_feedback.png": (("trailer", "hitch_rate"), np.arange(10.0, 121.0, 10.0))}


@pytest.mark.parametrize("name", sorted(CASES))
def test_figs_12_13_zoom_holds_the_trailer_mode_and_not_the_fast_poles(figures, name):
    fig, _ = figures[name]
    full, zoom = [a for a in fig.axes if not _is_colorbar(a)]
    setup = _setup()
    p = hitchdyn.nominal()
    keys, kph = CASES[name]
    (x0, x1), (y0, y1) = zoom.get_xlim(), zoom.get_ylim()
    fast = []
    for sch in [None] + [setup.schedules[k] for k in keys]:
        for u in kph / 3.6:
            A = _closed_loop(p, sch, u)
            m = hitchdyn.modal(A)
            z = m.mode("trailer")
            assert x0 <= z.real <= x1 and y0 <= abs(z.imag) <= y1, (u * 3.6, z)
            ev = np.linalg.eigvals(A)
            fast += list(ev[ev.real < -100.0])
    for z in fast:
        assert not x0 <= z.real <= x1
    if name.startswith("fig13"):
        assert fast, "Fig. 13 has fast real poles below -100 1/s"
        # the fast poles are on the full view, and the zoom is much narrower than it
        assert full.get_xlim()[0] <= min(z.real for z in fast)
        assert (x1 - x0) < 0.1 * (full.get_xlim()[1] - full.get_xlim()[0])
    assert x1 >= 0.0  # the imaginary axis is in view


@pytest.mark.parametrize("name", sorted(CASES))
def test_figs_12_13_speed_labels_exist_and_do_not_overlap(figures, name):
    fig, _ = figures[name]
    zoom = [a for a in fig.axes if not _is_colorbar(a)][1]
    labels = _labels(zoom)
    keys, kph = CASES[name]
    shown = [f"{v:.0f}" for v in kph if v in (10.0, 50.0, 80.0, 120.0)]
    assert sorted(t.get_text() for t in labels) == sorted(shown * (1 + len(keys)))
    _no_overlap(fig, zoom, labels)


# ------------------------------------------------------------------------------------------ Figs. 6-8
U120 = 120.0 / 3.6


def _branch(steer_deg, which):
    d = np.radians(np.asarray(steer_deg, dtype=float))
    z = np.zeros_like(d)
    cols = [d, z, z] if which == "front" else [z, d, z]
    return an.equilibrium_map(hitchdyn.nominal(), U120, np.column_stack(cols))


def _series(em):
    return [np.degrees(np.arctan2(em.x[:, 0], em.u)), np.degrees(em.x[:, 1]), np.degrees(em.x[:, 3])]


@pytest.mark.parametrize("panel,which", [(0, "front"), (1, "rear")])
def test_fig6_axes_lie_within_the_linear_tyre_range(figures, panel, which):
    fig, _ = figures["fig6_equilibria_steer.png"]
    ax = fig.axes[panel]
    steer = np.linspace(0.0, 10.0, 2001)
    em = _branch(steer, which)
    lin = em.linear_tyres
    assert lin[0] and not lin.all()
    first_out = steer[np.argmin(lin)]  # the bound lies between this steer and the one before
    ys = _series(em)
    lo = min(y[lin].min() for y in ys)
    hi = max(y[lin].max() for y in ys)
    x0, x1 = ax.get_xlim()
    y0, y1 = ax.get_ylim()
    assert x0 <= 0.0 and steer[lin].max() <= x1 <= 1.05 * first_out
    assert y0 <= lo and hi <= y1
    assert (y1 - y0) <= 1.2 * (hi - lo)
    # the steady states at 10 deg (far past the bound) are off the axes, and the legend says so
    assert any(not y0 <= y[-1] <= y1 for y in ys)
    text = " ".join(t.get_text() for t in ax.get_legend().get_texts())
    n_past = int((em.ok & ~lin).sum())
    assert "past the bound" in text and "outside the axes" in text and "linear-tyre bound reached" in text
    assert n_past > 0


def test_fig7_axes_lie_within_the_linear_tyre_range(figures):
    fig, _ = figures["fig7_equilibria_speed.png"]
    ax = fig.axes[0]
    speeds = np.linspace(20.0, 120.0, 41) / 3.6
    xs, ys, far = [], [], []
    for dd in (2.0, 4.0, 6.0, 8.0, 10.0):
        em = an.equilibrium_map(hitchdyn.nominal(), speeds, [math.radians(dd), 0.0, 0.0])
        xs += list(speeds[em.linear_tyres] * 3.6)
        ys += list(np.degrees(em.x[em.linear_tyres, 3]))
        far.append((speeds[-1] * 3.6, float(np.degrees(em.x[-1, 3])), bool(em.linear_tyres[-1])))
    x0, x1 = ax.get_xlim()
    y0, y1 = ax.get_ylim()
    span_x, span_y = max(xs) - min(xs), max(ys) - min(ys)
    assert x0 <= min(xs) and max(xs) <= x1 and y0 <= min(ys) and max(ys) <= y1
    assert (x1 - x0) <= 1.2 * span_x + 3.0 and (y1 - y0) <= 1.2 * span_y
    # 120 km/h at 10 deg is past the bound and off the axes
    assert not far[-1][2] and not x0 <= far[-1][0] <= x1
    text = " ".join(t.get_text() for t in ax.get_legend().get_texts())
    assert "past it" in text and "outside the axes" in text


def test_fig8_axes_lie_within_the_linear_tyre_range(figures):
    fig, _ = figures["fig8_poles_equilibria.png"]
    p = hitchdyn.nominal()
    steer = np.linspace(0.0, 2.0, 801)
    em = _branch(steer, "front")
    d_in = np.radians(steer[em.linear_tyres])
    d_in = d_in[np.linspace(0, d_in.size - 1, 12).astype(int)]
    for ax, mode in zip(fig.axes, ("vehicle", "trailer")):
        poles = []
        for d in d_in:
            xe = hitchdyn.equilibrium(p, U120, [d, 0.0, 0.0], model="nonlinear")
            poles.append(an.modes(p, U120, xe, [d, 0.0, 0.0], model="nonlinear").mode(mode))
        poles = np.array(poles)
        x0, x1 = ax.get_xlim()
        y0, y1 = ax.get_ylim()
        assert np.all((x0 <= poles.real) & (poles.real <= x1) & (y0 <= poles.imag) & (poles.imag <= y1)), mode
        span = max(np.ptp(poles.real), np.ptp(poles.imag))
        assert max(x1 - x0, y1 - y0) <= 2.0 * span, mode
        # the pole at 10 deg of front steer (past the bound) is off the axes
        xe = hitchdyn.equilibrium(p, U120, [math.radians(10.0), 0.0, 0.0], model="nonlinear")
        z = an.modes(p, U120, xe, [math.radians(10.0), 0.0, 0.0], model="nonlinear").mode(mode)
        assert not (x0 <= z.real <= x1 and y0 <= z.imag <= y1), mode
