"""The parametric study of SAE 2003-01-1321 (Figs. 2-10) on any parameter set, as one call.

:func:`run` computes every figure (PNG) and checks every finding F1-F9 by a number, then writes
``report.md`` with the figures embedded, each finding's predicate and threshold, the measured
numbers and whether it holds, ending with the line ``"N of M findings reproduced"``. A finding
that does not hold is a result, not an error; an exception is raised only when a computation fails.
With ``control=True`` (the default) the control part's findings and figures are added to the report
and the count, followed by the estimation part's (F14-F16: the controller on the Kalman filter's
estimate, ``_estimation_study``), which runs only when the control part did. With ``robustness=N``
the robustness part follows (F17: the schemes held at the set over N sampled trailers,
``_robustness_study``).

The figures and findings of the linear model live in ``_study_linear``, those of the nonlinear
models in ``_study_nonlinear`` and those of the control part in ``_control_study``; this module
runs them and writes the report.
"""

from __future__ import annotations

import importlib
import math
import sys
from pathlib import Path
from typing import Callable, List, Optional, Tuple

from ._findings import Finding
from ._params import Params, nominal
from ._progress import Progress, check_progress, progress_bar
from ._study_common import (F1_NEAR, F3_OVERSHOOT, F7_SMALL, F8_DB, F8_STEP, F9_ERR, THETA_FIG10, U_FIG2, U_FIG5,
                            U_LOW)
from ._study_linear import _fig2, _fig3, _fig4, _fig5, _map
from ._study_nonlinear import _fig8, _fig9, _fig10, _fig67

__all__ = ["run", "write_report", "U_FIG2", "U_FIG5", "U_LOW", "THETA_FIG10", "F1_NEAR", "F3_OVERSHOOT", "F7_SMALL",
           "F8_DB", "F8_STEP", "F9_ERR"]


def _print_line(msg: str) -> None:
    """Print a step's line to stderr (the command line's report when tqdm is not installed)."""
    print(msg, file=sys.stderr, flush=True)


# The parts of the study after the figures of the paper: (name, module).
_PARTS = (("control", "hitchdyn._control_study"), ("estimation", "hitchdyn._estimation_study"),
          ("robustness", "hitchdyn._robustness_study"))


def _part_steps(module: str) -> int:
    """The steps a part announces (its ``STEPS``); 1 when it cannot be imported (its failure is then
    the part's, reported when it runs)."""
    try:
        return int(getattr(importlib.import_module(module), "STEPS", 1))
    except Exception:  # noqa: BLE001 - the part's import is tried again, and reported, when it runs
        return 1


class _Steps:
    """The study's progress over its steps: a step is done when the next one starts or its part ends;
    a part that announces fewer steps than planned is counted up to its planned end when it ends, one
    that announces more does not pass it, so ``done`` rises to ``total`` whatever the parts say."""

    def __init__(self, total: int, update, describe, say):
        self.total, self.update, self.describe, self.say = total, update, describe, say
        self.done, self.end, self.running = 0, 0, False

    def part(self, steps: int) -> None:
        """A part of ``steps`` steps begins (the previous one has ended)."""
        self.end = min(self.total, self.end + steps)

    def step(self, what: str) -> None:
        """A step begins: its line, and the previous step is done."""
        self._finish()
        self.describe(what.strip())
        if self.say is not None:
            self.say(what)
        self.running = True

    def _finish(self) -> None:
        if self.running and self.done < self.end:
            self.done += 1
            self.update(1)
        self.running = False

    def end_part(self) -> None:
        """The current part has ended: counted up to its planned end."""
        self._finish()
        if self.done < self.end:
            self.update(self.end - self.done)
            self.done = self.end


# --------------------------------------------------------------------------------- report
def _fmt(v: float) -> str:
    if isinstance(v, float) and not math.isfinite(v):
        return str(v)
    return f"{v:.6g}"


def write_report(findings: List[Finding], figures: List[str], out: Path, p: Params, title: str,
                 failed: Optional[str] = None) -> Path:
    """Write ``report.md``: the parameter set, every finding with its predicate, numbers and result,
    the figures, and the closing line ``"N of M findings reproduced"``."""
    lines = [f"# {title}", "", "The parametric study of SAE 2003-01-1321 (Deng & Kang, 2003), Figs. 2-10, "
             "computed by hitchdyn on the parameter set below (SI units).", "", "| field | value |", "|---|---|"]
    lines += [f"| {k} | {v:g} |" for k, v in p.to_dict().items()]
    lines += ["", "## Findings", ""]
    for f in findings:
        lines += [f"### {f.id}: {'holds' if f.holds else 'does not hold'}", "", f.title, "",
                  f"*Predicate:* {f.predicate}", "", "| measured | value |", "|---|---|"]
        lines += [f"| {k} | {_fmt(v)} |" for k, v in f.measured.items()]
        lines += ["", f"*Result:* {'holds' if f.holds else 'does not hold'}."]
        if f.note:
            lines += ["", f.note]
        lines += [""] + [f"![{fig}]({fig})" for fig in f.figures] + [""]
    shown = {fig for f in findings for fig in f.figures}
    extra = [fig for fig in figures if fig not in shown]
    if extra:
        lines += ["## Other figures", ""] + [f"![{fig}]({fig})" for fig in extra] + [""]
    if failed:
        lines += ["## Computation failure", "", f"**{failed}**; its findings are missing from the count.", ""]
    n = sum(1 for f in findings if f.holds)
    lines += [f"{n} of {len(findings)} findings reproduced"]
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def run(p: Optional[Params] = None, out_dir="study", progress: Progress = None,
        control: bool = True, robustness: int = 0) -> Tuple[List[Finding], Path]:
    """Run the whole study and write the figures and ``report.md`` into ``out_dir``.

    Parameters
    ----------
    p : Params, optional
        The parameter set (default :func:`hitchdyn.nominal`).
    out_dir : path
        Output directory (created).
    progress : None, bool or callable
        None/True: a tqdm bar over the study's steps (a figure or a group of findings each), named by
        the step running, when tqdm is installed; False: none; a callable: called as
        ``progress(done, total)`` in steps, after each. The command line ``hitchdyn study`` shows the
        bar (or, without tqdm, a line per step on stderr); ``--quiet`` shows neither.
    control : bool
        Include the control part (findings and figures of the stability control) and the estimation
        part after it (F14-F16).
    robustness : int
        Sampled trailers of the robustness part (F17, after the estimation part; 0: none, the default).

    Returns
    -------
    findings : list of Finding
    report : Path

    Raises
    ------
    TypeError
        For a ``progress`` that is not None, a bool or a callable (before any step runs).
    """
    return _run(p, out_dir, progress, control, robustness, None)


def _run(p: Optional[Params], out_dir, progress: Progress, control: bool, robustness: int,
         say: Optional[Callable[[str], None]]) -> Tuple[List[Finding], Path]:
    """:func:`run`, with ``say`` called with a line of text per step (None: no lines)."""
    import matplotlib

    check_progress(progress)
    if matplotlib.get_backend().lower() not in ("agg", "pdf", "svg", "ps", "cairo") and "inline" not in \
            matplotlib.get_backend().lower():
        matplotlib.use("Agg")
    p = nominal() if p is None else p
    if not isinstance(p, Params):
        raise TypeError(f"p must be a hitchdyn.Params, got {type(p).__name__}")
    if isinstance(robustness, bool) or not isinstance(robustness, int) or robustness < 0:
        raise ValueError(f"robustness = {robustness!r} is invalid: must be an integer >= 0 (sampled trailers)")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    steps = [("Fig. 2: root locus over speed (F1, F2)", lambda: _fig2(p, out)[:2]),
             ("Fig. 3: step steer (F3)", lambda: [_fig3(p, out)]),
             ("Fig. 4: trailer mass sweep (F4)", lambda: [_fig4(p, out)]),
             ("Fig. 5: trailer CG sweep (F5)", lambda: [_fig5(p, out)]),
             ("Stability map over trailer mass and CG position", lambda: extra.append(_map(p, out)) or []),
             ("Figs. 6, 7: equilibria (F6)", lambda: [_fig67(p, out)]),
             ("Fig. 8: poles at equilibria (F7)", lambda: [_fig8(p, out)]),
             ("Fig. 9: Bode and step at two operating points (F8)", lambda: [_fig9(p, out)]),
             ("Fig. 10: large hitch angle at low speed (F9)", lambda: [_fig10(p, out)])]
    parts = (_PARTS[:2] if control else ()) + (_PARTS[2:] if control and robustness > 0 else ())
    part_steps = [_part_steps(module) for _, module in parts]
    update, close, describe = progress_bar(progress, len(steps) + sum(part_steps), "study", "step")
    tick = _Steps(len(steps) + sum(part_steps), update, describe, say)
    findings: List[Finding] = []
    extra: List[str] = []
    failure: Optional[BaseException] = None
    part = ""
    try:
        tick.part(len(steps))
        for k, (what, fn) in enumerate(steps, 1):
            tick.step(f"[{k}/{len(steps)}] {what}")
            findings += fn()
        tick.end_part()
        figures = [fig for f in findings for fig in f.figures] + extra
        for (name, module), n_steps in zip(parts, part_steps):
            tick.part(n_steps)
            if say is not None:
                say(f"[+] {name} part")
            try:
                mod = importlib.import_module(module)
                if name == "robustness":
                    pf, pfig = mod.run(p, out, robustness, tick.step)
                else:
                    pf, pfig = mod.run(p, out, tick.step)
                findings += list(pf)
                figures += list(pfig)
            except Exception as e:  # the report is still written, then the failure is raised
                failure, part = e, name
                break
            tick.end_part()
    finally:
        close()
    report = write_report(findings, figures, out, p, "hitchdyn study report",
                          failed=None if failure is None else f"the {part} part failed: {type(failure).__name__}: {failure}")
    if failure is not None:
        raise failure
    n = sum(1 for f in findings if f.holds)
    if say is not None:
        say(f"{n} of {len(findings)} findings reproduced; report: {report}")
    return findings, report
