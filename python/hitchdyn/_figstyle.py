"""The one style of every figure of the study (the paper part, the control, estimation and robustness
parts): matplotlib settings applied by :func:`styled`, the saving helper :func:`save`, and the placement of
point labels so that no two of them overprint (:func:`place_labels`)."""

from __future__ import annotations

import functools
from pathlib import Path
from typing import List, Optional, Sequence, Tuple

#: matplotlib settings of every study figure: text sizes in points, the grid, the layout engine.
STYLE = {
    "font.size": 9.0,
    "axes.titlesize": 9.0,
    "axes.labelsize": 9.0,
    "figure.titlesize": 10.0,
    "xtick.labelsize": 8.0,
    "ytick.labelsize": 8.0,
    "legend.fontsize": 8.0,
    "legend.title_fontsize": 8.0,
    "axes.grid": True,
    "axes.grid.which": "major",
    "axes.axisbelow": True,
    "grid.alpha": 0.3,
    "figure.constrained_layout.use": True,
    "savefig.dpi": 130,
}

#: Size [pt] of the labels placed at points (speeds on a root locus and the like).
LABEL_SIZE = 7.0

#: Resolution of the saved PNGs [dots per inch].
DPI = 130

#: Every text size a study figure may use [pt].
TEXT_SIZES = frozenset({STYLE["font.size"], STYLE["axes.titlesize"], STYLE["axes.labelsize"], STYLE["figure.titlesize"],
                        STYLE["xtick.labelsize"], STYLE["ytick.labelsize"], STYLE["legend.fontsize"], LABEL_SIZE})

#: gid of the annotations :func:`place_labels` moves.
LABEL_GID = "hitchdyn-point-label"


def _plt():
    import matplotlib.pyplot as plt

    return plt


def styled(fn):
    """Decorator: the figure function ``fn`` runs under :data:`STYLE`."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        import matplotlib

        with matplotlib.rc_context(STYLE):
            return fn(*args, **kwargs)

    return wrapper


def save(fig, out: Path, name: str) -> str:
    """Place the point labels on the final layout, write ``out / name`` at :data:`DPI` and close the figure."""
    place_labels(fig)
    fig.savefig(Path(out) / name, dpi=DPI)
    _plt().close(fig)
    return name


def point_label(ax, text: str, xy: Tuple[float, float], **kw):
    """An annotation at the data point ``xy`` that :func:`place_labels` may move around its point
    (with a thin leader line once it sits away from it)."""
    ann = ax.annotate(text, xy, xytext=(4, 4), textcoords="offset points", fontsize=LABEL_SIZE,
                      annotation_clip=True, gid=LABEL_GID,
                      arrowprops=dict(arrowstyle="-", lw=0.5, color="0.4", shrinkA=0, shrinkB=2), **kw)
    ann.set_in_layout(False)
    return ann


#: Offsets [pt] tried for a label, nearest first: right-above, right-below, left-above, left-below, and
#: the same further out.
_OFFSETS: List[Tuple[float, float]] = []
for _r in (4.0, 10.0, 18.0, 28.0, 40.0):
    _OFFSETS += [(_r, _r), (_r, -_r - 6.0), (-_r - 24.0, _r), (-_r - 24.0, -_r - 6.0), (_r, -3.0), (-_r - 24.0, -3.0),
                 (-10.0, _r + 2.0), (-10.0, -_r - 10.0)]


def _overlap(a, b) -> float:
    w = min(a.x1, b.x1) - max(a.x0, b.x0)
    h = min(a.y1, b.y1) - max(a.y0, b.y0)
    return w * h if w > 0 and h > 0 else 0.0


def _inside(bb, box) -> bool:
    return bb.x0 >= box.x0 and bb.x1 <= box.x1 and bb.y0 >= box.y0 and bb.y1 <= box.y1


def place_labels(fig, labels: Optional[Sequence] = None) -> None:
    """Move the point labels of ``fig`` (those made by :func:`point_label`, or ``labels``) so that no two
    of their text boxes overlap, each inside its axes and off its axes' legend: greedily, each label takes
    the first offset of :data:`_OFFSETS` that is free, else the one of least overlap. Labels whose point
    lies outside its axes are not drawn and take no room."""
    if labels is None:
        labels = [t for ax in fig.axes for t in ax.texts if t.get_gid() == LABEL_GID]
    if not labels:
        return
    from matplotlib.text import Text
    from matplotlib.transforms import Bbox

    fig.canvas.draw()  # the final layout: label positions are in points from their data point
    r = fig.canvas.get_renderer()
    placed, dots = {}, {}
    for ann in labels:  # every labelled point, a box of 3 pt around it: a label should keep off them
        ax = ann.axes
        x, y = ax.transData.transform(ann.xy)
        h = 3.0 * fig.dpi / 72.0
        dots.setdefault(id(ax), []).append(Bbox.from_extents(x - h, y - h, x + h, y + h))
    for ann in labels:
        ax = ann.axes
        box = ax.get_window_extent(r)
        if not ann.get_visible() or not _inside_point(ax, ann.xy, box):
            continue
        taken = placed.setdefault(id(ax), [])
        if not taken:
            leg = ax.get_legend()
            if leg is not None:
                taken.append(leg.get_window_extent(r))
        best, best_cost = None, float("inf")
        for off in _OFFSETS:
            ann.xyann = off
            bb = Text.get_window_extent(ann, r)
            # another label or the legend weighs far more than a point; leaving the axes is never chosen
            cost = 1e3 * sum(_overlap(bb, o) for o in taken) + sum(_overlap(bb, o) for o in dots[id(ax)]) + \
                (0.0 if _inside(bb, box) else 1e12)
            if cost < best_cost:
                best, best_cost = off, cost
            if cost == 0.0:
                break
        ann.xyann = best
        ann.arrow_patch.set_visible(max(abs(best[0]), abs(best[1])) > 6.0)
        taken.append(Text.get_window_extent(ann, r))


def _inside_point(ax, xy, box) -> bool:
    x, y = ax.transData.transform(xy)
    return box.x0 <= x <= box.x1 and box.y0 <= y <= box.y1
