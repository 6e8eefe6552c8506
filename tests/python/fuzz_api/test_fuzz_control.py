"""Fuzz: Riccati / LQR and zero-order hold, the design, the gain schedule, the controller and the
closed loop."""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import hitchdyn as hd
from hitchdyn import MAX_HITCH_ANGLE, MIN_SPEED, Status

from _fuzz_oracle import (
    increasing, _floats, array_class, choice_class, covers, EITHER, expect, finite, flag_class, fuzz, INVALID, MAX_STEER,
    params_class, real_class, real_number, speed_class, state_ok, TINY, VALID
)

from _fuzz_strategies import (
    _cls, _PRESETS, _steer, any_float, draw_args, finite_float, FLAG, junk, MODEL, optional, presented, PROGRESS,
    progress_check, progress_class, SPEED, STATE, valid_params, valid_speed, valid_state, wild_array, wild_params,
    WILD_REAL, wild_speed
)


RK4_REFUSAL = r"^t has a step of \S+ s, too long for RK4 on this model: its fastest pole \S+ rad/s needs dt <= (\S+) s$"


# ================================================================================ Riccati, c2d
_ric_extreme = st.one_of(st.floats(-10, 10), st.sampled_from([0.0, -0.0, TINY, 1e-300, 1e300, -1e300]))


@functools.lru_cache(maxsize=None)
def _riccati_sized(n, m, extreme):
    el = _ric_extreme if extreme else st.floats(-10, 10)

    def build(v):
        A, B, L, Qw, Lr, rscale, Rw, psd_q, pd_r, one_d = v
        Q = L @ L.T if psd_q < 4 else Qw  # mostly symmetric PSD and PD, as required
        R = Lr @ Lr.T + rscale * np.eye(m) if pd_r < 4 else Rw
        return A, (B[:, 0] if m == 1 and one_d else B), Q, R  # a single input may be 1-D
    dense = st.nothing()  # every entry drawn: hypothesis would otherwise fill most of a matrix with one value
    return st.tuples(hnp.arrays(np.float64, (n, n), elements=el, fill=dense), hnp.arrays(np.float64, (n, m), elements=el, fill=dense),
                     hnp.arrays(np.float64, (n, n), elements=st.floats(-3, 3)), hnp.arrays(np.float64, (n, n), elements=el),
                     hnp.arrays(np.float64, (m, m), elements=st.floats(-3, 3)), st.sampled_from([1.0, 1e-6, 1e6]),
                     hnp.arrays(np.float64, (m, m), elements=el), st.integers(0, 4), st.integers(0, 4),
                     st.booleans()).map(build)


#: (A, B, Q, R) with 1..13 states and 1..5 inputs (13 and 5 beyond the documented bounds), Q mostly
#: PSD and R mostly PD; entries moderate, or (one problem in four) mixed with 0, subnormals and 1e300.
riccati_problems = st.tuples(st.integers(1, 13), st.integers(1, 5), st.sampled_from([False, False, False, True])).flatmap(
    lambda nme: _riccati_sized(*nme))
wild_riccati = st.tuples(wild_array((2, 2)), wild_array((2, 1)), wild_array((2, 2)), wild_array((1, 1)))


def _riccati_classes(A, B, Q, R):
    a, b = _floats(A), _floats(B)
    fin = lambda x: bool(np.all(np.isfinite(x)))  # noqa: E731
    n = (1 if a.ndim == 0 else a.shape[0] if a.ndim == 2 else None) if a is not None else None  # a scalar is 1 x 1
    m = (1 if b.ndim in (0, 1) else b.shape[1] if b.ndim == 2 else None) if b is not None else None
    c = _cls(A=array_class(A, lambda x: (x.ndim == 0 or (x.ndim == 2 and x.shape[0] == x.shape[1] and 1 <= x.shape[0] <= 12)) and fin(x)))
    c["B"] = array_class(B, lambda x: n is not None and ((x.ndim == 0 and n == 1) or (x.ndim in (1, 2) and x.shape[0] == n
                         and 1 <= (x.shape[1] if x.ndim == 2 else 1) <= 4)) and fin(x))
    if c["A"] == INVALID and c["B"] != INVALID:
        c["B"] = EITHER  # B's rows are judged against A
    c["Q"] = array_class(Q, lambda x: n is not None and (x.shape == (n, n) or (n == 1 and x.shape == ())) and fin(x))
    c["R"] = array_class(R, lambda x: m is not None and (x.shape == (m, m) or (m == 1 and x.shape == ())) and fin(x))
    for k in ("Q", "R"):
        if c[k] == INVALID and INVALID in (c["A"], c["B"]):
            c[k] = EITHER  # judged against a bad A or B
    return c


# a refused weight is named with its bound (A and B are finite where the classes call them valid)
RICCATI_STATUS = (r"^(lqr|dlqr): Q must be symmetric and positive semi-definite \(asymmetry and smallest eigenvalue "
                  r"within 1e-10 of its largest entry\)",
                  r"^(lqr|dlqr): R must be symmetric \(asymmetry within 1e-10 of its largest entry\) and positive "
                  r"definite")


@covers("lqr", "dlqr")
@fuzz(260)
@given(st.booleans(), st.one_of(riccati_problems, riccati_problems, wild_riccati))
def test_lqr_and_dlqr(discrete, problem):
    A, B, Q, R = problem
    fn = hd.dlqr if discrete else hd.lqr

    def check(out):
        K, S, E = out
        a = np.asarray(A, dtype=float)
        n = a.shape[0] if a.ndim else 1
        assert S.shape == (n, n) and K.shape[1] == n and E.shape == (n,)
        finite(out)
        # documented: the stabilising solution (python-control's convention)
        if discrete:
            assert np.all(np.abs(E) < 1), E
        else:
            assert np.all(E.real < 0), E

    expect(fn, dict(A=A, B=B, Q=Q, R=R), _riccati_classes(A, B, Q, R), check, status=RICCATI_STATUS)


@covers("c2d")
@fuzz(130)
@given(st.one_of(riccati_problems, riccati_problems, wild_riccati), st.one_of(st.floats(1e-4, 1.0), st.floats(1e-4, 1.0), WILD_REAL))
def test_c2d(problem, Ts):
    A, B, _, _ = problem
    c = _riccati_classes(A, B, np.eye(1), np.eye(1))
    c = {k: c[k] for k in ("A", "B")}
    c["Ts"] = real_class(Ts, lambda f: math.isfinite(f) and f > 0)

    def check(out):
        Ad, Bd = out
        a = np.asarray(A, dtype=float)
        n = a.shape[0] if a.ndim else 1
        assert Ad.shape == (n, n) and Bd.shape[0] == n
        finite(out)

    expect(hd.c2d, dict(A=A, B=B, Ts=Ts), c, check, status=(r"^c2d: ",))


# ================================================================================ design
WEIGHTS = (st.one_of(st.none(), st.tuples(st.floats(0, 100), st.floats(0, 100), st.floats(0, 100)),
                     st.tuples(finite_float, finite_float, finite_float).map(lambda w: tuple(abs(x) for x in w))),
           st.one_of(junk, st.lists(any_float, max_size=4), st.just("abc"), st.just([1.0, "a", 2.0])))
RHO = (st.one_of(st.none(), st.floats(1e-3, 100), st.sampled_from([TINY, 1e-300, 1e300])), WILD_REAL)
SCHEME = (st.sampled_from(["full", "full", "full", "hitch_rate", "trailer", "vehicle"]),
          st.one_of(junk, st.just("Full"), st.just(["full"])))
DESIGN_PARAMS = (st.one_of(st.sampled_from(_PRESETS), valid_params()), wild_params)
DESIGN_SPEED = (st.one_of(st.floats(2.0, 45.0), st.sampled_from([MIN_SPEED, 1e6])), WILD_REAL)
DESIGN_STATUS = (r"^design: no stabilising start", r"^structured design: ", r"^energy_weights: the combination is unstable",
                 r"^(lqr|dlqr): ", r"^design: the cost \(8\) is not finite", r"^energy_weights: ")


def _weights_class(w):
    if w is None:
        return VALID
    if isinstance(w, (str, bytes, dict)):
        return INVALID
    try:
        items = list(w)
    except TypeError:
        return INVALID
    if len(items) != 3:
        return INVALID
    cs = [real_class(x, lambda f: math.isfinite(f) and f >= 0) for x in items]
    return INVALID if INVALID in cs else (VALID if all(c == VALID for c in cs) else EITHER)


def _design_check(d):
    assert isinstance(d, hd.Design)
    finite(d)
    assert np.all(d.poles.real < 0), d.poles  # every scheme returns a stabilising gain
    finite(d.closed_loop)


LIMITS = (st.one_of(st.none(), st.sampled_from(["default", "stability_first"]),
                    st.builds(hd.control.Limits, *[st.floats(1e-3, 10.0)] * 5)),
          st.one_of(junk, st.just("aggressive"), st.just(hd.nominal())))


@covers("design", "default_weights", "control.energy_weights", "control.step_cost")
@fuzz(40)
@given(st.data())
def test_design(data):
    lim = draw_args(data, dict(limits=LIMITS))
    expect(hd.default_weights, lim, _cls(limits=VALID if lim["limits"] is None or isinstance(lim["limits"], hd.control.Limits)
                                          or lim["limits"] in ("default", "stability_first") else INVALID),
           lambda wr: (finite(wr), all(x > 0 for x in wr[0]) or pytest.fail("weights <= 0"), wr[1] > 0 or pytest.fail("rho <= 0")))
    w = draw_args(data, dict(p=DESIGN_PARAMS, u=optional(SPEED), T_rho=(st.floats(0.01, 10), WILD_REAL)))
    expect(hd.control.energy_weights, w,
           _cls(p=params_class(w["p"]), u=VALID if w["u"] is None else speed_class(w["u"]),
                T_rho=real_class(w["T_rho"], lambda f: math.isfinite(f) and f > 0)),
           lambda wr: (finite(wr), all(x >= 0 for x in wr[0]) or pytest.fail("weights < 0"), wr[1] > 0 or pytest.fail("rho <= 0")),
           status=DESIGN_STATUS)
    a = draw_args(data, dict(p=DESIGN_PARAMS, u=DESIGN_SPEED, scheme=SCHEME, weights=WEIGHTS, rho=RHO,
                             K0=(st.one_of(st.none(), hnp.arrays(np.float64, 6, elements=st.floats(-1, 1))), wild_array((6,)))))
    cls = _cls(p=params_class(a["p"]), u=speed_class(a["u"]), scheme=choice_class(a["scheme"], hd.SCHEMES),
               weights=_weights_class(a["weights"]),
               rho=VALID if a["rho"] is None else real_class(a["rho"], lambda f: math.isfinite(f) and f > 0),
               K0=VALID if a["K0"] is None else array_class(a["K0"], lambda v: v.size == 6 and bool(np.all(np.isfinite(v)))))
    d = expect(hd.design, a, cls, _design_check, status=DESIGN_STATUS)
    if d is not None:
        K = data.draw(st.one_of(st.none(), wild_array((6,)), hnp.arrays(np.float64, 6, elements=st.floats(-1, 1))), "K")
        expect(hd.control.step_cost, dict(prob_or_design=d, K=K),
               _cls(K=VALID if K is None else array_class(K, lambda v: v.shape == (6,) and bool(np.all(np.isfinite(v))))),
               real_number(0.0, allow_inf=True))  # documented: inf if unstable
    for bad in (None, "design", hd.nominal()):
        expect(hd.control.step_cost, dict(prob_or_design=bad), _cls(prob_or_design=INVALID), lambda c: None)


@functools.lru_cache(maxsize=None)
def _schedule():
    p = hd.nominal()
    return p, hd.design_schedule(p, [5.0, 15.0, 25.0, 35.0], "full")


SPEEDS = (st.one_of(st.sampled_from([[10.0], [10.0, 20.0], [5.0, 15.0, 30.0]]),
                    hnp.arrays(np.float64, st.integers(1, 3), elements=st.floats(2.0, 40.0), unique=True).map(np.sort)),
          st.one_of(wild_array((3,)), st.just(np.arange(1.0, 67.0)), st.just([20.0, 10.0]), st.just([10.0, 10.0])))


def _speeds_class(s):
    return array_class(s, lambda v: 1 <= v.size <= 64 and bool(np.all(np.isfinite(v) & (v >= MIN_SPEED)))
                       and increasing(v.reshape(-1)))


def _schedule_check(g):
    assert isinstance(g, hd.GainSchedule)
    finite((g.speeds, g.Kx, g.Kref, g.Kff))
    for d in g.designs:
        _design_check(d)


@covers("design_schedule", "control.fixed_schedule", "GainSchedule.gains", "GainSchedule.controller")
@fuzz(25)
@given(st.data())
def test_design_schedule(data):
    a = draw_args(data, dict(p=DESIGN_PARAMS, speeds=SPEEDS, scheme=SCHEME, weights=WEIGHTS, rho=RHO, progress=PROGRESS))
    cls = _cls(p=params_class(a["p"]), speeds=_speeds_class(a["speeds"]), scheme=choice_class(a["scheme"], hd.SCHEMES),
               weights=_weights_class(a["weights"]), progress=progress_class(a["progress"]),
               rho=VALID if a["rho"] is None else real_class(a["rho"], lambda f: math.isfinite(f) and f > 0))

    def check(g):
        _schedule_check(g)
        progress_check(a["progress"], g.speeds.size)  # documented: in speeds, after each design

    g = expect(hd.design_schedule, a, cls, check, status=DESIGN_STATUS)
    q, g0 = _schedule()
    g = g0 if g is None else g
    u = data.draw(st.one_of(st.floats(0, 50), WILD_REAL), "u")
    expect(g.gains, dict(u=u), _cls(u=real_class(u)), finite)
    expect(hd.control.fixed_schedule, dict(d=g.designs[0], speeds=a["speeds"]), _cls(speeds=_speeds_class(a["speeds"])),
           _schedule_check)
    expect(hd.control.fixed_schedule, dict(d="design", speeds=[10.0]), _cls(d=INVALID), lambda g: None)
    expect(g.controller, dict(p=q, Ts=1e-3), {}, lambda c: isinstance(c, hd.Controller) or pytest.fail("not a Controller"))


# ================================================================================ the controller
CONTROLLER_SPEC = dict(
    p=(st.one_of(st.just(hd.nominal()), valid_params()), wild_params),
    schedule=(st.builds(lambda: _schedule()[1]), st.one_of(junk, st.builds(lambda: _schedule()[1].designs[0]))),
    Ts=(st.one_of(st.floats(1e-4, 0.1), st.sampled_from([TINY, 1e308, 1.5])), WILD_REAL),
    max_angle=(st.one_of(st.floats(0.01, 1.5), st.sampled_from([TINY, math.nextafter(MAX_STEER, 0.0)])), WILD_REAL),
    max_rate=(st.one_of(st.floats(0.01, 10.0), st.sampled_from([TINY, 1e308])), WILD_REAL))
TICK_SPEC = dict(x=(st.one_of(valid_state, hnp.arrays(np.float64, 4, elements=any_float)), wild_array((4,))),
                 delta_f=(st.one_of(_steer, any_float), junk), u=(st.one_of(st.floats(0.0, 50.0), any_float), junk))


def _reference_stable(p, speeds):
    """README: the setup refuses a schedule speed where the reference vehicle (eq. 5) is not stable:
    the bicycle model's A (the zero-sideslip rear steer is a feedforward, it leaves A alone)."""
    try:
        return all(np.max(np.linalg.eigvals(hd.bicycle_model(p, float(u))[0]).real) < 0 for u in speeds)
    except ValueError:  # no finite bicycle model at this speed: refused as well
        return False


@covers("Controller", "Controller.tick", "Controller.reset", "Controller.gains")
@fuzz(200)
@given(st.data())
def test_controller(data):
    p, g = _schedule()
    a = draw_args(data, CONTROLLER_SPEC)
    p_cls = params_class(a["p"])
    if p_cls == VALID and isinstance(a["schedule"], hd.GainSchedule) and not _reference_stable(a["p"], a["schedule"].speeds):
        p_cls = INVALID  # an oversteering set above its critical speed: the message names the schedule speed
    cls = _cls(p=p_cls, schedule=VALID if isinstance(a["schedule"], hd.GainSchedule) else INVALID,
               Ts=real_class(a["Ts"], lambda f: math.isfinite(f) and f > 0),
               max_angle=real_class(a["max_angle"], lambda f: 0 < f < MAX_STEER),
               max_rate=real_class(a["max_rate"], lambda f: math.isfinite(f) and f > 0))
    c = expect(hd.Controller, a, cls, lambda c: isinstance(c, hd.Controller) or pytest.fail("not a Controller"),
               also=("speeds",))
    if c is None:
        c = hd.Controller(p, g)
    # tick: any real measurement, steer and speed (nan and inf included) give a finite command
    for _ in range(data.draw(st.integers(1, 4), "ticks")):
        t = draw_args(data, TICK_SPEC)
        x, df, u = t["x"], t["delta_f"], t["u"]
        prev = c.last_command

        def check(out):
            cmd, status = out
            lim = c._c
            assert isinstance(cmd, float) and math.isfinite(cmd) and isinstance(status, Status)
            # documented limits, |delta_r| <= max_angle and |delta_r[k] - delta_r[k-1]| <= max_rate Ts
            # (1e-12 relative: the rounding of the clamps)
            assert abs(cmd) <= lim.max_angle * (1 + 1e-12), (cmd, lim.max_angle)
            assert abs(cmd - prev) <= lim.max_rate * lim.Ts * (1 + 1e-12) + 1e-300, (cmd, prev)
            bad_measurement = not (np.all(np.isfinite(np.asarray(x, dtype=float))) and math.isfinite(float(df)))
            bad_speed = not g.speeds[0] <= float(u) <= g.speeds[-1]
            # documented fallbacks, either one when both apply (their order is not specified);
            # a fallback steers towards zero
            if bad_measurement or bad_speed:
                want = ({Status.FallbackMeasurement} if bad_measurement else set()) | ({Status.FallbackSpeed} if bad_speed else set())
                assert status in want, status
                assert abs(cmd) <= abs(prev) and cmd * prev >= 0, (cmd, prev)
            finite(c.reference_state)
            assert c.last_command == cmd

        expect(c.tick, t, _cls(x=array_class(x, lambda v: v.shape == (4,)), delta_f=real_class(df, lambda f: True),
                               u=real_class(u, lambda f: True)), check)
    u = data.draw(st.one_of(st.floats(0, 50), WILD_REAL), "u")
    expect(c.gains, dict(u=u), _cls(u=real_class(u)), finite)
    c.reset()
    assert c.last_command == 0.0 and np.all(c.reference_state == 0.0) and c.Ts > 0


@functools.lru_cache(maxsize=None)
def _closed_loop_spec(n, dt):
    return dict(
        p=(st.just(hd.nominal()), st.one_of(valid_params(), wild_params)),
        u=(st.floats(3.0, 40.0), st.one_of(valid_speed, wild_speed)),
        t=(presented(st.just(np.arange(n) * dt)), wild_array((n,), size_bounded=False)),
        delta_f=(presented(hnp.arrays(np.float64, n, elements=_steer)), wild_array((n,), size_bounded=False)),
        x0=optional(STATE), model=MODEL,
        theta_limit=(st.floats(0.1, MAX_HITCH_ANGLE), WILD_REAL), reset=FLAG,
        controller=(st.builds(lambda: _closed_loop_controllers()[0]),
                    st.one_of(junk, st.builds(lambda: _schedule()[1]))))


@functools.lru_cache(maxsize=None)
def _closed_loop_controllers():
    p, g = _schedule()
    return (hd.Controller(p, g, Ts=2e-3),)


@covers("simulate_closed_loop")
@fuzz(160)
@given(st.integers(2, 60), st.sampled_from([1e-3, 2e-3, 2e-3, 5e-3, 3e-3, TINY]), st.data())
def test_simulate_closed_loop(n, dt, data):
    a = draw_args(data, _closed_loop_spec(n, dt))
    c = a["controller"]
    ta = _floats(a["t"])

    def grid_ok(v):
        v = v.reshape(-1)
        if v.size < 2 or not np.all(np.isfinite(v)):
            return False
        with np.errstate(all="ignore"):
            d = float(v[1] - v[0])
            tol = 1e-6 * abs(d) + 8.0 * np.finfo(float).eps * float(np.max(np.abs(v)))
            if not (math.isfinite(d) and d > 0) or np.max(np.abs(np.diff(v) - d)) > tol:
                return False
            ratio = c.Ts / d
        return math.isfinite(ratio) and round(ratio) >= 1 and abs(ratio - round(ratio)) <= 1e-6 * ratio

    is_controller = isinstance(c, hd.Controller)
    cls = _cls(p=params_class(a["p"]), u=speed_class(a["u"]), controller=VALID if is_controller else INVALID,
               t=array_class(a["t"], grid_ok) if is_controller else EITHER,
               delta_f=array_class(a["delta_f"], lambda v: ta is not None and v.reshape(-1).shape == ta.reshape(-1).shape
                                   and bool(np.all(np.isfinite(v))) and bool(np.all(np.abs(v) < MAX_STEER))),
               x0=VALID if a["x0"] is None else array_class(a["x0"], state_ok), model=choice_class(a["model"], hd.MODELS),
               theta_limit=real_class(a["theta_limit"], lambda f: 0 < f <= MAX_HITCH_ANGLE), reset=flag_class(a["reset"]))
    if cls["t"] == INVALID and cls["delta_f"] == INVALID:
        cls["delta_f"] = EITHER  # delta_f is judged against t

    def check(r):
        k = r.t.shape[0]
        assert k >= 1 and r.x.shape == (k, 4) and r.x_ref.shape == (k, 2) and r.delta_r.shape == (k,)
        finite((r.t, r.x, r.x_ref, r.delta_r, r.delta_r_applied, r.tick_status))
        assert isinstance(r.plant_status, Status)
        assert (k == np.asarray(a["t"]).size) == (r.plant_status == Status.Ok)
        assert 0 <= r.warnings <= r.ticks

    expect(hd.simulate_closed_loop, a, cls, check,
           status=(r"^controller Ts = \S+ s must be a whole multiple of dt", RK4_REFUSAL), also=("Ts",))


