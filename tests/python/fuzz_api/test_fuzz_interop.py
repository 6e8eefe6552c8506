"""Fuzz: the python-control systems of the plant and the controller, and the plot of a simulation."""

from __future__ import annotations

import copy
import functools
import math
import tempfile
import warnings
from pathlib import Path

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

import control

import hitchdyn as hd
from hitchdyn import control as hc

from _fuzz_oracle import choice_class, covers, expect, finite, flag_class, fuzz, INVALID, params_class, real_class, \
    speed_class, state_ok, VALID

from _fuzz_strategies import _cls, draw_args, FLAG, junk, MODEL, optional, PARAMS, SPEED, STATE, WILD_REAL

#: The refusal of a valid input: the sample time is outside RK4's stability region at rest.
STEP_REFUSAL = (r"^dt = \S+ s is too long for RK4 on the \w+ model at rest: "
                r"its fastest pole \S+ rad/s needs dt <= \S+ s$")

NAME = (st.one_of(st.none(), st.text(max_size=4)), junk)


def _name_class(v):
    return VALID if v is None or (isinstance(v, str) and v and "." not in v) else INVALID


_DT = st.one_of(st.none(), st.floats(1e-4, 0.02), st.sampled_from([1e-3, 5e-3, 0.05, 1.0, 1e-300]))
IOSYS_SPEC = dict(p=PARAMS, u=SPEED, model=MODEL, dt=(_DT, WILD_REAL), name=NAME)


def _dt_class(v):
    return VALID if v is None else real_class(v, lambda f: math.isfinite(f) and f > 0.0)


@covers("to_iosystem")
@fuzz(200)
@given(st.data())
def test_to_iosystem(data):
    a = draw_args(data, IOSYS_SPEC)
    cls = _cls(p=params_class(a["p"]), u=speed_class(a["u"]), model=choice_class(a["model"], hd.MODELS),
               dt=_dt_class(a["dt"]), name=_name_class(a["name"]))

    def check(sys):
        assert isinstance(sys, control.NonlinearIOSystem)
        assert sys.state_labels == list(hd.STATE_NAMES) and sys.input_labels == list(hd.INPUT_NAMES)
        assert sys.output_labels == list(hd.STATE_NAMES)
        assert sys.isctime(strict=True) if a["dt"] is None else sys.dt == float(a["dt"])
        # at rest with no steer the derivative is zero and a step stays at rest
        f = sys._rhs(0.0, np.zeros(4), np.zeros(3))
        finite(f)
        np.testing.assert_array_equal(f, np.zeros(4))
        np.testing.assert_array_equal(sys._out(0.0, np.zeros(4), np.zeros(3)), np.zeros(4))

    expect(hd.to_iosystem, a, cls, check, status=(STEP_REFUSAL,))


@functools.lru_cache(maxsize=None)
def _controller():
    p = hd.nominal()
    g = hc.design_schedule(p, np.array([10.0, 20.0, 30.0]), "full")
    c = hd.Controller(p, g, Ts=2e-3)
    for k in range(3):  # a state that is not the reset one
        _ = c.tick(np.array([0.01, 0.02, 0.0, 0.003 * k]), 0.01, 20.0)
    return c


@covers("Controller.to_iosystem")
@fuzz(120)
@given(st.data())
def test_controller_to_iosystem(data):
    c = _controller()
    a = draw_args(data, dict(reset=FLAG, name=NAME))
    before = (c.reference_state.copy(), c.last_command)
    cls = _cls(reset=flag_class(a["reset"]), name=_name_class(a["name"]))

    def check(sys):
        assert isinstance(sys, control.NonlinearIOSystem) and sys.dt == c.Ts
        assert sys.output_labels == ["delta_r"] and sys.ninputs == 6 and sys.nstates == 3
        z0 = np.zeros(3) if bool(a["reset"]) else np.array([*before[0], before[1]])
        w = np.array([0.01, 0.0, 0.0, 0.001, 0.02, 20.0])
        d = copy.copy(c)
        if bool(a["reset"]):
            d.reset()
        dr, _ = d.tick(w[:4], w[4], w[5])
        assert sys._out(0.0, z0, w)[0] == dr
        np.testing.assert_array_equal(sys._rhs(0.0, z0, w), [*d.reference_state, d.last_command])

    expect(c.to_iosystem, a, cls, check)
    np.testing.assert_array_equal(c.reference_state, before[0])
    assert c.last_command == before[1]


@functools.lru_cache(maxsize=None)
def _run():
    t = np.linspace(0.0, 0.5, 51)
    return hd.simulate(hd.nominal(), 20.0, np.zeros(4), t, [0.01, 0.0, 0.0])


_STATES = st.one_of(st.lists(st.sampled_from(hd.STATE_NAMES), min_size=1, max_size=4).map(tuple),
                    st.permutations(hd.STATE_NAMES))
_WILD_STATES = st.one_of(junk, st.just(()), st.just("theta"), st.just(["v", "V"]), st.just(np.array(["v"])),
                         st.just([["v"]]), st.lists(st.sampled_from(hd.STATE_NAMES), min_size=1, max_size=2))


def _states_class(v):
    ok = isinstance(v, (list, tuple)) and len(v) > 0 and all(isinstance(s, str) and s in hd.STATE_NAMES for s in v)
    return VALID if ok else INVALID


@covers("SimResult.plot")
@fuzz(40)
@given(st.data())
def test_simresult_plot(data):
    import matplotlib.pyplot as plt

    r = _run()
    a = draw_args(data, dict(states=(_STATES, _WILD_STATES), ax=(st.none(), st.one_of(junk, st.just([None])))))
    cls = _cls(states=_states_class(a["states"]), ax=VALID if a["ax"] is None else INVALID)

    def check(out):
        try:
            assert len(out.axes) == len(a["states"]) == len(out.lines)
            for ax, ln, s in zip(out.axes, out.lines, a["states"]):
                assert ax.figure is out.figure
                np.testing.assert_array_equal(ln.get_ydata(), r.state(s))
        finally:
            plt.close(out.figure)

    expect(r.plot, a, cls, check)
    plt.close("all")


X0 = optional(STATE)
FMU_SPEC = dict(model=MODEL, params=optional(PARAMS), u=SPEED, x0=X0)


def _x0_class(v):
    if v is None:
        return VALID
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            a = np.asarray(v, dtype=float)
    except (TypeError, ValueError, OverflowError, Warning):
        return INVALID
    return VALID if state_ok(a) else INVALID


@covers("fmu.export")
@fuzz(40)
@given(st.data())
def test_fmu_export(data):
    import zipfile

    a = draw_args(data, FMU_SPEC)
    cls = _cls(model=choice_class(a["model"], hd.MODELS), u=speed_class(a["u"]),
               params=VALID if a["params"] is None else params_class(a["params"]), x0=_x0_class(a["x0"]))
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "plant.fmu"

        def check(out):
            assert out == path and path.is_file()
            with zipfile.ZipFile(path) as z:
                names = set(z.namelist())
                assert {"modelDescription.xml", "resources/hitchdyn_start.txt",
                        f"binaries/{hd.fmu.PLATFORM}/{hd.fmu.MODEL_IDENTIFIER}.so"} <= names
                start = dict(line.split() for line in z.read("resources/hitchdyn_start.txt").decode().splitlines()
                             if not line.startswith("#"))
            p = hd.nominal() if a["params"] is None else a["params"]
            assert {f: float(start[f]) for f in hd.FIELDS} == p.to_dict()  # the set, to the bit
            assert float(start["u"]) == float(a["u"]) and int(start["model"]) == hd.MODELS.index(a["model"])
            x0 = np.zeros(4) if a["x0"] is None else np.asarray(a["x0"], dtype=float)
            assert [float(start[s]) for s in hd.STATE_NAMES] == [float(v) for v in x0]

        expect(lambda **kw: hd.fmu.export(path, **kw), a, cls, check)
        if any(c == INVALID for c in cls.values()):
            assert not path.exists()  # a refusal writes nothing


@functools.lru_cache(maxsize=None)
def _controller_designs():
    """A gain schedule and a filter design over one grid of speeds, for the nominal set."""
    from hitchdyn import estimation as est

    p = hd.nominal()
    speeds = [5.0, 15.0, 25.0, 35.0]
    gains = hd.design_schedule(p, speeds, "full")
    sched = est.design_schedule(p, speeds, est.default_sensors(hitch_angle=True), est.ProcessNoise(200.0, 150.0, 20.0))
    return p, gains, sched


def _reference_stable(p, speeds):
    """The controller refuses a schedule speed where the reference vehicle (eq. 5, the bicycle
    model) is not stable (docs/controller.md), as test_fuzz_control's oracle has it."""
    try:
        return all(np.max(np.linalg.eigvals(hd.bicycle_model(p, float(u))[0]).real) < 0 for u in speeds)
    except ValueError:
        return False


def _controllers():
    p, gains, _ = _controller_designs()
    return st.sampled_from([gains, hd.Controller(p, gains, Ts=1e-3)])


def _estimators():
    from hitchdyn import estimation as est

    _, _, sched = _controller_designs()
    return st.sampled_from([sched, est.Estimator(sched), est.Estimator(sched, gate=[math.inf] * 4)])


CONTROLLER_FMU_SPEC = dict(
    controller=(st.deferred(_controllers), st.one_of(junk, st.deferred(lambda: st.just(_controller_designs()[1].Kx)))),
    estimator=(st.deferred(_estimators), st.one_of(junk, st.deferred(lambda: st.just(_controller_designs()[1])))),
    params=(st.one_of(st.none(), st.just(hd.nominal()), PARAMS[0]), PARAMS[1]),
    Ts=(st.one_of(st.none(), st.just(1e-3), st.floats(1e-4, 1e-2)), WILD_REAL),
    max_angle=(st.one_of(st.none(), st.floats(0.01, 1.5)), WILD_REAL),
    max_rate=(st.one_of(st.none(), st.floats(0.01, 10.0)), WILD_REAL))


@covers("fmu.export_controller")
@fuzz(60)
@given(st.data())
def test_fmu_export_controller(data):
    import zipfile

    from hitchdyn import estimation as est

    _, gains, sched = _controller_designs()
    a = draw_args(data, CONTROLLER_FMU_SPEC)
    own = isinstance(a["controller"], hd.Controller)
    opt = lambda v, ok: VALID if v is None else (INVALID if own else real_class(v, ok))  # noqa: E731
    p_cls = VALID if a["params"] is None else (INVALID if own else params_class(a["params"]))
    if p_cls == VALID and a["params"] is not None and not _reference_stable(a["params"], gains.speeds):
        p_cls = INVALID  # the controller refuses the schedule for this vehicle, naming the speed
    cls = _cls(controller=VALID if isinstance(a["controller"], (hd.GainSchedule, hd.Controller)) else INVALID,
               estimator=VALID if isinstance(a["estimator"], (est.Estimator, est.EstimatorSchedule)) else INVALID,
               params=p_cls, Ts=opt(a["Ts"], lambda f: math.isfinite(f) and abs(f - sched.Ts) <= 1e-9 * sched.Ts),
               max_angle=opt(a["max_angle"], lambda f: 0 < f < math.pi / 2),
               max_rate=opt(a["max_rate"], lambda f: math.isfinite(f) and f > 0))
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "controller.fmu"

        def check(out):
            assert out == path and path.is_file()
            with zipfile.ZipFile(path) as z:
                assert {"modelDescription.xml", "resources/hitchdyn_controller.txt",
                        f"binaries/{hd.fmu.PLATFORM}/{hd.fmu.CONTROLLER_MODEL_IDENTIFIER}.so"} <= set(z.namelist())
                rec = {}
                for line in z.read("resources/hitchdyn_controller.txt").decode().splitlines():
                    key, n, *vals = line.split()
                    assert int(n) == len(vals), key
                    rec[key] = np.array([float(v) for v in vals])
            p = hd.nominal() if own or a["params"] is None else a["params"]
            assert {f: float(rec[f][0]) for f in hd.FIELDS} == p.to_dict()  # the set, to the bit
            want = np.column_stack([gains.speeds, gains.Kx, gains.Kref, gains.Kff]).ravel()
            assert np.array_equal(rec["gain"], want) and rec["Ts"][0] == sched.Ts
            if not own and a["max_angle"] is not None:
                assert rec["max_angle"][0] == float(a["max_angle"])
            gate = a["estimator"].gate if isinstance(a["estimator"], est.Estimator) else est.ESTIMATOR_GATE
            assert list(rec["gate"]) == list(gate)

        expect(lambda **kw: hd.fmu.export_controller(path, **kw), a, cls, check, also=("speeds",))
        if any(c == INVALID for c in cls.values()):
            assert not path.exists()  # a refusal writes nothing
