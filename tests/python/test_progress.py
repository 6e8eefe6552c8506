"""The ``progress=`` keyword of the long calls (grid, sweep, design_schedule, the study, montecarlo):
reports rising to (total, total), results the same bit for bit whatever its value (a map or an
untracked sweep then runs in blocks), refusals named as in one call, TypeError for a bad value,
silence without tqdm, and Ctrl-C between blocks."""

from __future__ import annotations

import signal
import sys

import numpy as np
import pytest

import hitchdyn as hd
from hitchdyn import _progress, _sweeps, study

P = hd.nominal()
M2 = np.linspace(300.0, 3000.0, 7)
FRACTION = np.linspace(-0.3, 0.95, 5)  # b2 < 0 (CG behind the axle) included: unstable nodes
SPEEDS = np.linspace(0.5, 40.0, 250)
BAD = [1, 0.0, "yes", np.bool_(True), object(), [lambda d, t: None]]


def _recorder():
    calls = []
    return calls, lambda done, total: calls.append((done, total))


def _assert_reports(calls, total, n_min=1):
    """Monotone (done, total) reports ending at (total, total)."""
    assert len(calls) >= n_min, calls
    assert all(t == total for _, t in calls), calls
    done = [d for d, _ in calls]
    assert all(0 < a < b for a, b in zip(done, done[1:])), done
    assert done[-1] == total


def _same(a, b, fields):
    """The same arrays, bit for bit (NaN where a point failed included), or None in both."""
    for f in fields:
        x, y = getattr(a, f), getattr(b, f)
        if x is None or y is None:
            assert x is None and y is None, f
            continue
        assert x.dtype == y.dtype and x.shape == y.shape, f
        assert x.tobytes() == y.tobytes(), f


GRID_FIELDS = ("values1", "values2", "abscissa", "zeta_trailer", "critical_speed", "status")
SWEEP_FIELDS = ("values", "eigenvalues", "damping", "natural_frequency", "damped_frequency", "trailer_share",
                "labels", "status")


@pytest.fixture
def large(monkeypatch):
    """Every call counts as large, so the default (a tqdm bar) runs in blocks too."""
    monkeypatch.setattr(_sweeps, "_LARGE_SECONDS", 0.0)


@pytest.fixture
def no_tqdm(monkeypatch):
    """tqdm not installed: its import fails."""
    monkeypatch.setitem(sys.modules, "tqdm", None)
    monkeypatch.setitem(sys.modules, "tqdm.auto", None)
    assert not _progress.tqdm_available()


# ----------------------------------------------------------------------------- grid
@pytest.mark.parametrize("what", ["modes", "abscissa"])
@pytest.mark.parametrize("critical", [False, True])
def test_grid_in_blocks_is_the_one_call_bit_for_bit(what, critical, large):
    kw = dict(scale_inertia1=True, critical=critical, u_max=40.0, what=what)
    one = hd.grid(P, "m2", M2, "b2/l2", FRACTION, 25.0, progress=False, **kw)
    calls, rec = _recorder()
    blocks = hd.grid(P, "m2", M2, "b2/l2", FRACTION, 25.0, progress=rec, **kw)
    _assert_reports(calls, M2.size, n_min=M2.size)  # 7 rows: a block each
    _same(one, blocks, GRID_FIELDS)
    _same(one, hd.grid(P, "m2", M2, "b2/l2", FRACTION, 25.0, **kw), GRID_FIELDS)  # the default: a tqdm bar
    _same(one, hd.grid(P, "m2", M2, "b2/l2", FRACTION, 25.0, progress=True, **kw), GRID_FIELDS)
    assert np.any(one.status == 0) and np.any(one.abscissa > 0) and np.any(one.abscissa < 0)


def test_a_long_grid_reports_at_most_a_hundred_blocks(large):
    v1 = np.linspace(300.0, 3000.0, 250)
    calls, rec = _recorder()
    g = hd.grid(P, "m2", v1, "Ct", [6e4, 1.2e5], 25.0, what="abscissa", progress=rec)
    _assert_reports(calls, v1.size, n_min=100)
    assert len(calls) == 100
    _same(hd.grid(P, "m2", v1, "Ct", [6e4, 1.2e5], 25.0, what="abscissa", progress=False), g, GRID_FIELDS)


def test_a_small_grid_runs_in_one_call_unless_a_callable_asks(monkeypatch):
    seen = []
    real = _sweeps._core.grid_sweep
    monkeypatch.setattr(_sweeps._core, "grid_sweep", lambda *a: seen.append(len(a[3])) or real(*a))
    hd.grid(P, "m2", M2, "b2/l2", FRACTION, 25.0)  # small: one call, whether tqdm is installed or not
    hd.grid(P, "m2", M2, "b2/l2", FRACTION, 25.0, progress=True)
    hd.grid(P, "m2", M2, "b2/l2", FRACTION, 25.0, progress=False)
    assert seen == [M2.size] * 3
    hd.grid(P, "m2", M2, "b2/l2", FRACTION, 25.0, progress=lambda d, t: None)
    assert seen[3:] == [1] * M2.size


@pytest.mark.parametrize("critical", [False, True])
def test_a_bad_node_in_a_later_block_is_named_as_in_one_call(critical):
    v1 = np.r_[M2, -1.0, 500.0]  # row 7 is invalid: m2 < 0
    kw = dict(critical=critical, u_max=40.0)
    with pytest.raises(hd.ParameterError) as one:
        hd.grid(P, "m2", v1, "b2/l2", FRACTION, 25.0, progress=False, **kw)
    calls, rec = _recorder()
    with pytest.raises(hd.ParameterError) as blocks:
        hd.grid(P, "m2", v1, "b2/l2", FRACTION, 25.0, progress=rec, **kw)
    assert str(blocks.value) == str(one.value) and "values1[7]" in str(one.value)
    assert (blocks.value.field, blocks.value.value, blocks.value.bound) == (one.value.field, one.value.value,
                                                                          one.value.bound)
    # a critical map checks every node before its first block: nothing reported
    assert calls == [] if critical else len(calls) == 7


# ----------------------------------------------------------------------------- sweep
@pytest.mark.parametrize("what, tracking", [("modes", False), ("poles", None)])
def test_an_untracked_sweep_in_blocks_is_the_one_call_bit_for_bit(what, tracking, large):
    one = hd.sweep(P, "u", SPEEDS, what=what, tracking=tracking, progress=False)
    calls, rec = _recorder()
    blocks = hd.sweep(P, "u", SPEEDS, what=what, tracking=tracking, progress=rec)
    _assert_reports(calls, SPEEDS.size, n_min=100)
    _same(one, blocks, SWEEP_FIELDS)
    _same(one, hd.sweep(P, "u", SPEEDS, what=what, tracking=tracking), SWEEP_FIELDS)


def test_a_tracked_sweep_is_one_call_reported_at_its_end(large):
    one = hd.sweep(P, "m2", M2, u=20.0, scale_inertia=True, progress=False)
    calls, rec = _recorder()
    got = hd.sweep(P, "m2", M2, u=20.0, scale_inertia=True, progress=rec)
    assert calls == [(M2.size, M2.size)]
    _same(one, got, SWEEP_FIELDS)
    _same(one, hd.sweep(P, "m2", M2, u=20.0, scale_inertia=True), SWEEP_FIELDS)


def test_a_bad_value_in_a_later_block_of_a_sweep_is_named_as_in_one_call():
    v = np.r_[np.linspace(300.0, 3000.0, 300), -1.0]
    with pytest.raises(hd.ParameterError) as one:
        hd.sweep(P, "m2", v, u=20.0, tracking=False, progress=False)
    with pytest.raises(hd.ParameterError) as blocks:
        hd.sweep(P, "m2", v, u=20.0, tracking=False, progress=lambda d, t: None)
    assert str(blocks.value) == str(one.value) and "values[300]" in str(one.value)


# ----------------------------------------------------------------------------- design_schedule
def test_design_schedule_reports_each_speed_and_designs_the_same():
    sp = [10.0, 20.0, 30.0]
    one = hd.design_schedule(P, sp, "vehicle", progress=False)
    calls, rec = _recorder()
    got = hd.design_schedule(P, sp, "vehicle", progress=rec)
    assert calls == [(1, 3), (2, 3), (3, 3)]
    for g in (got, hd.design_schedule(P, sp, "vehicle"), hd.design_schedule(P, sp, "vehicle", progress=True)):
        for f in ("speeds", "Kx", "Kref", "Kff"):
            assert getattr(g, f).tobytes() == getattr(one, f).tobytes(), f


# ----------------------------------------------------------------------------- refusals
@pytest.mark.parametrize("bad", BAD, ids=lambda b: type(b).__name__)
def test_a_bad_progress_is_a_type_error_before_any_work(bad, monkeypatch):
    def no_work(*a, **k):
        raise AssertionError("work started before the progress was checked")

    for name in ("grid_sweep", "abscissa_grid", "modal_sweep", "pole_sweep"):
        monkeypatch.setattr(_sweeps._core, name, no_work)
    calls = [lambda: hd.grid(P, "m2", M2, "b2/l2", FRACTION, 25.0, progress=bad),
             lambda: hd.sweep(P, "u", SPEEDS, progress=bad),
             lambda: hd.design_schedule(P, [10.0, 20.0], "vehicle", progress=bad),
             lambda: study.run(P, "never-written", progress=bad)]
    for call in calls:
        with pytest.raises(TypeError, match=r"^progress must be None, a bool or a callable, got "):
            call()


def test_a_bad_progress_is_refused_by_montecarlo():
    sched = hd.control.fixed_schedule(hd.design(P, 20.0, "vehicle"), [20.0])
    with pytest.raises(TypeError, match="progress"):
        hd.robustness.montecarlo(P, sched, 2, 0, progress="bar")


# ----------------------------------------------------------------------------- without tqdm
def test_without_tqdm_the_default_is_silent_and_runs_in_one_call(no_tqdm, large, capfd, monkeypatch):
    one = hd.grid(P, "m2", M2, "b2/l2", FRACTION, 25.0, progress=False)
    seen = []
    real = _sweeps._core.grid_sweep
    monkeypatch.setattr(_sweeps._core, "grid_sweep", lambda *a: seen.append(len(a[3])) or real(*a))
    _same(one, hd.grid(P, "m2", M2, "b2/l2", FRACTION, 25.0), GRID_FIELDS)
    _same(one, hd.grid(P, "m2", M2, "b2/l2", FRACTION, 25.0, progress=True), GRID_FIELDS)
    assert seen == [M2.size, M2.size]
    hd.design_schedule(P, [10.0, 20.0], "vehicle")
    hd.sweep(P, "u", SPEEDS, tracking=False)
    out, err = capfd.readouterr()
    assert out == "" and err == ""


def test_with_tqdm_the_default_shows_a_bar_on_stderr(large, capfd, monkeypatch):
    pytest.importorskip("tqdm")
    monkeypatch.setattr(_progress, "BAR_DELAY", 0.0)
    hd.grid(P, "m2", M2, "b2/l2", FRACTION, 25.0)
    out, err = capfd.readouterr()
    assert out == "" and "grid" in err and f"/{M2.size}" in err


# ----------------------------------------------------------------------------- Ctrl-C
@pytest.mark.parametrize("how", ["raise", "signal"])
def test_an_interrupt_between_blocks_propagates(how, large):
    def stop(done, total):
        if done >= 2:
            if how == "raise":
                raise KeyboardInterrupt
            signal.raise_signal(signal.SIGINT)  # Python's handler: KeyboardInterrupt at once

    # Python's own SIGINT handler for the test (a process started in the background by a shell
    # without job control inherits SIGINT as ignored, and Python then installs none)
    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt):
            hd.grid(P, "m2", M2, "b2/l2", FRACTION, 25.0, critical=True, u_max=40.0, progress=stop)
        with pytest.raises(KeyboardInterrupt):
            hd.sweep(P, "u", SPEEDS, tracking=False, progress=stop)
        with pytest.raises(KeyboardInterrupt):
            hd.design_schedule(P, [10.0, 20.0, 30.0], "vehicle", progress=stop)
    finally:
        signal.signal(signal.SIGINT, old)
    # the next call runs whole
    _same(hd.grid(P, "m2", M2, "b2/l2", FRACTION, 25.0, progress=False),
          hd.grid(P, "m2", M2, "b2/l2", FRACTION, 25.0, progress=lambda d, t: None), GRID_FIELDS)


# ----------------------------------------------------------------------------- the study
def test_study_steps_rise_to_the_total_whatever_its_parts_announce():
    calls, rec = _recorder()
    lines = []
    steps = study._Steps(6, lambda k: calls.append(k), lambda s: None, lines.append)
    steps.part(2)
    steps.step("a")
    steps.step("b")
    steps.end_part()
    steps.part(3)  # announces one step of three
    steps.step("c")
    steps.end_part()
    steps.part(1)  # announces three steps of one
    for s in ("d", "e", "f"):
        steps.step(s)
    steps.end_part()
    assert lines == list("abcdef")
    # a step done as the next starts; the short part counted up to its end, the long one not past it
    assert np.cumsum(calls).tolist() == [1, 2, 3, 5, 6]


def test_study_parts_declare_the_steps_they_announce():
    import hitchdyn._control_study as cs
    import hitchdyn._estimation_study as es
    import hitchdyn._robustness_study as rs

    assert cs.STEPS == 5 + len(cs.SNAKING_PRESETS) and es.STEPS == 3 and rs.STEPS == 1


def test_cli_study_progress(tmp_path, monkeypatch, no_tqdm):
    from hitchdyn import __main__ as cli

    seen = {}
    monkeypatch.setattr(study, "run", lambda p, out, progress=None, robustness=0: seen.update(run=progress))
    monkeypatch.setattr(study, "_run", lambda p, out, progress, control, robustness, say: seen.update(say=say))
    assert cli.main(["study", "--out", str(tmp_path), "--quiet"]) == 0
    assert seen == {"run": False}
    assert cli.main(["study", "--out", str(tmp_path)]) == 0  # no tqdm: a line per step on stderr
    assert seen["say"] is study._print_line


def test_cli_study_with_tqdm_shows_the_bar_then_the_summary(tmp_path, monkeypatch, capfd):
    pytest.importorskip("tqdm")
    from hitchdyn import __main__ as cli

    seen = {}
    finding = study.Finding("F1", "t", "p", {"x": 1.0}, True)

    def run(p, out, progress=None, robustness=0):
        seen.update(progress=progress)
        return [finding, finding], tmp_path / "report.md"

    monkeypatch.setattr(study, "run", run)
    assert cli.main(["study", "--out", str(tmp_path)]) == 0
    assert seen == {"progress": None}
    assert capfd.readouterr().err == f"2 of 2 findings reproduced; report: {tmp_path / 'report.md'}\n"
