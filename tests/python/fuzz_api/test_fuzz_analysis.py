"""Fuzz: modal analysis, sweeps and maps, the critical speed, equilibrium maps and the responses."""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import hitchdyn as hd
from hitchdyn import FIELDS, MIN_SPEED, Params

from _fuzz_oracle import (
    increasing, _floats, _modal_check, _statespace_check, _truth, array_class, choice_class, covers, EITHER, expect, finite,
    flag_class, fuzz, HUGE, INVALID, params_class, real_class, real_number, speed_class, state_ok, steer_ok, TINY,
    VALID
)

from _fuzz_strategies import (
    _cls, _square, _steer, draw_args, FLAG, junk, LABEL, MODEL, optional, PARAMS, PROGRESS, progress_check,
    progress_class, SPEED, STATE, STEER, valid_speed, valid_steer, wild_array, WILD_REAL
)


# ================================================================================ modal analysis
def _pair_check(wz):
    wn, zeta = wz
    finite(wn)
    if wn > 0:
        finite(zeta)
    else:  # documented: a pole at the origin has no damping ratio (omega_n = 0 says so)
        assert math.isnan(zeta)


def _modal_methods(m, label):
    cls = _cls(label=choice_class(label, ("vehicle", "trailer")))
    status = (r"^label = .* has no eigenvalues",) if not (isinstance(label, str) and label in m.labels) else ()
    expect(m.mode, dict(label=label), cls, finite, status=status)
    expect(m.damping_of, dict(label=label), cls, real_number(-1.0, 1.0), status=status)
    expect(m.frequency_of, dict(label=label), cls, real_number(0.0), status=status)
    expect(m.pair, dict(label=label), cls, _pair_check, status=(r"^label = .*: the mode has \d eigenvalues, a pair needs 2",))


_moderate = st.one_of(st.floats(-1e3, 1e3), st.sampled_from([0.0, -0.0, TINY, -TINY, 1e-300, 1e100, -1e100]),
                      st.floats(-1e100, 1e100))


def _moderate_square(n):
    """Entries within 1e100 (see _near_defective)."""
    return _square(n, _moderate)


def _near_defective(A):
    """Whether two distinct eigenvalues of A lie within 1e-100 |A| of each other, or A's entries
    exceed 1e100. There the eigenvector back-substitution divides by the eigenvalue gap and can
    overflow: the core now refuses that with a NonFinite status (it used to hand back NaN with Ok;
    test_regressions_core.py holds the case), and a reducible, badly scaled matrix keeps only
    the absolute accuracy eps |A| (the core balances, but without LAPACK's permutations). Such
    matrices are left out of test_modal, whose oracle expects an accurate decomposition."""
    a = _floats(A)
    if a is None or a.shape not in ((2, 2), (4, 4)) or not np.all(np.isfinite(a)):
        return False
    if np.abs(a).max() > 1e100:
        return True
    ev = np.linalg.eigvals(a)
    gaps = np.abs(ev[:, None] - ev[None, :])[np.triu_indices(len(ev), 1)]
    return bool(np.any((gaps > 0) & (gaps < 1e-100 * max(np.abs(a).sum(), 1e-300))))


@covers("modal", "ModalResult.mode", "ModalResult.damping_of", "ModalResult.frequency_of", "ModalResult.pair")
@fuzz(260)
@given(st.one_of(st.sampled_from([2, 4]).flatmap(_moderate_square), st.sampled_from([2, 4]).flatmap(_moderate_square),
                 wild_array((4, 4)), hnp.arrays(np.float64, (3, 3), elements=st.floats(-1, 1))),
       st.one_of(LABEL[0], LABEL[0], LABEL[1]))
def test_modal(A, label):
    assume(not _near_defective(A))
    a = _floats(A)
    cls = _cls(A=array_class(A, lambda v: v.shape in ((2, 2), (4, 4)) and bool(np.all(np.isfinite(v)))))
    m = expect(hd.modal, dict(A=A), cls, lambda m: _modal_check(m, a.shape[0]), status=(r"^modal: ",))
    if m is not None:
        _modal_methods(m, label)


@covers("modes", "to_statespace")
@fuzz(160)
@given(st.sampled_from(["modes", "to_statespace"]), st.data())
def test_modes_and_statespace(which, data):
    a = draw_args(data, dict(p=PARAMS, u=SPEED, x=optional(STATE), delta=optional(STEER), model=MODEL))
    label = data.draw(st.one_of(LABEL[0], LABEL[1]), "label")
    cls = _cls(p=params_class(a["p"]), u=speed_class(a["u"]), model=choice_class(a["model"], hd.MODELS),
               x=VALID if a["x"] is None else array_class(a["x"], state_ok),
               delta=VALID if a["delta"] is None else array_class(a["delta"], steer_ok))
    if which == "modes":
        m = expect(hd.modes, a, cls, lambda m: _modal_check(m, 4))
        if m is not None:
            _modal_methods(m, label)
    else:
        expect(hd.to_statespace, a, cls, _statespace_check(3, 5))


# ================================================================================ sweeps and maps
_NAMES = ("u", "b2/l2") + tuple(FIELDS)
NAME = (st.sampled_from(_NAMES), st.one_of(junk, st.just("U"), st.just("l2")))
_sweep_values = hnp.arrays(np.float64, st.integers(1, 12), elements=st.one_of(st.floats(0.5, 60.0), st.floats(0.05, 0.95)))
VALUES = (_sweep_values, wild_array((4,), size_bounded=False))


def _values_class(p, name, values, scale_inertia):
    """Every value must make a valid set (and speed) with the base set p (README: the batch is
    checked before it runs)."""
    if not (isinstance(name, str) and name in _NAMES) or not isinstance(p, Params):
        return EITHER if array_class(values, lambda v: v.ndim == 1 and v.size >= 1 and bool(np.all(np.isfinite(v)))) != INVALID \
            else INVALID

    def ok(arr):
        if arr.ndim != 1 or arr.size < 1 or not np.all(np.isfinite(arr)):
            return False
        for v in arr.tolist():  # Python floats: an overflow gives inf, not a numpy warning
            d = p.to_dict()
            if name == "u":
                if not v >= MIN_SPEED:
                    return False
                continue
            if name == "b2/l2":
                d["b2"], d["a2"] = v * p.l2, (1 - v) * p.l2
            else:
                d[name] = v
                if name == "m2" and scale_inertia:
                    d["Iz2"] = p.Iz2 * v / p.m2
            if not all(math.isfinite(d[k]) and d[k] > 0 for k in FIELDS if k != "b2") or not (d["a2"] + d["b2"] > 0):
                return False
        return True

    return array_class(values, ok)


def _sweep_check(n_states):
    def check(sw):
        assert isinstance(sw, hd.Sweep)
        k = sw.values.shape[0]
        assert sw.eigenvalues.shape == (k, n_states) and sw.status.shape == (k,)
        ok = sw.status == 0
        for f in ("eigenvalues", "damping", "natural_frequency", "damped_frequency", "trailer_share"):
            arr = getattr(sw, f)
            finite(arr[ok], f"Sweep.{f}[ok]")
            assert np.all(np.isnan(arr[~ok])), f"Sweep.{f}: a failed point must be NaN (flagged by its status)"
        assert np.all(sw.labels[ok] >= 0) and np.all(sw.labels[~ok] == -1)
        finite(sw.values)
    return check


def _sweep_methods(sw, label):
    cls = _cls(label=choice_class(label, ("vehicle", "trailer")))
    k = sw.values.shape[0]
    # per point, flagged (inf damping, NaN frequency and pair) only where the point failed or,
    # for the bicycle model, where there is no trailer mode; elsewhere finite
    fine = (sw.status == 0) & (sw.model == "linear" or label == "vehicle")

    def per_point(arr):
        assert arr.shape == (k,)
        finite(arr[fine])

    expect(sw.branch_labels, {}, {}, lambda b: set(b) <= {"vehicle", "trailer"} or pytest.fail(str(b)))
    expect(sw.mode_branches, dict(label=label), cls, lambda b: all(isinstance(i, int) for i in b) or pytest.fail(str(b)))
    expect(sw.mode_damping, dict(label=label), cls, per_point)
    expect(sw.mode_frequency, dict(label=label), cls, per_point)
    expect(sw.mode_upper, dict(label=label), cls, per_point)
    expect(sw.mode_pair, dict(label=label), cls, lambda wz: [per_point(wz[0])] and per_point(wz[1]))


@covers("sweep", "analysis.speed_sweep", "Sweep.branch_labels", "Sweep.mode_branches", "Sweep.mode_damping",
        "Sweep.mode_frequency", "Sweep.mode_pair", "Sweep.mode_upper")
@fuzz(200)
@given(st.booleans(), st.data())
def test_sweep(speed_only, data):
    model_pair = (st.sampled_from(["linear", "bicycle"]), st.one_of(junk, st.just("nonlinear")))
    label = data.draw(st.one_of(LABEL[0], LABEL[1]), "label")
    if speed_only:
        a = draw_args(data, dict(p=PARAMS, speeds=VALUES, model=model_pair))
        cls = _cls(p=params_class(a["p"]), model=choice_class(a["model"], ("linear", "bicycle")),
                   speeds=_values_class(a["p"], "u", a["speeds"], False))
        sw = expect(hd.analysis.speed_sweep, a, cls, _sweep_check(4 if a["model"] == "linear" else 2))
    else:
        a = draw_args(data, dict(p=PARAMS, name=NAME, values=VALUES, u=optional(SPEED), scale_inertia=FLAG, model=model_pair,
                                 tracking=FLAG, progress=PROGRESS))
        name, u, scale = a["name"], a["u"], a["scale_inertia"]
        name_ok = isinstance(name, str) and name in _NAMES
        u_cls = (VALID if u is None else speed_class(u)) if name == "u" else (INVALID if u is None else speed_class(u))
        scale_cls = flag_class(scale)
        also = ()
        if _truth(scale) and name_ok and name != "m2":
            scale_cls, also = INVALID, ("name",)  # documented: scale_inertia applies to "m2" only
        cls = _cls(p=params_class(a["p"]), name=VALID if name_ok else INVALID, u=u_cls,
                   model=choice_class(a["model"], ("linear", "bicycle")), scale_inertia=scale_cls,
                   tracking=flag_class(a["tracking"]), progress=progress_class(a["progress"]),
                   values=_values_class(a["p"], name, a["values"], bool(_truth(scale))))

        def check(sw):
            _sweep_check(4 if a["model"] == "linear" else 2)(sw)
            progress_check(a["progress"], sw.values.shape[0])

        sw = expect(hd.sweep, a, cls, check, also=also)
    if sw is not None:
        _sweep_methods(sw, label)


_grid_values = (hnp.arrays(np.float64, st.integers(1, 3), elements=st.one_of(st.floats(0.5, 50.0), st.floats(0.05, 0.95))),
                wild_array((2,), size_bounded=False))


@covers("grid")
@fuzz(80)
@given(st.data())
def test_grid(data):
    a = draw_args(data, dict(p=PARAMS, name1=NAME, values1=_grid_values, name2=NAME, values2=_grid_values, u=SPEED,
                             scale_inertia1=FLAG, scale_inertia2=FLAG, critical=FLAG,
                             u_max=(st.floats(MIN_SPEED, 200.0), WILD_REAL), progress=PROGRESS))
    n1, n2, s1, s2 = a["name1"], a["name2"], a["scale_inertia1"], a["scale_inertia2"]
    ok_name = lambda n: isinstance(n, str) and n in _NAMES  # noqa: E731
    crit = flag_class(a["critical"])
    cls = _cls(p=params_class(a["p"]), u=speed_class(a["u"]), name1=VALID if ok_name(n1) else INVALID,
               name2=VALID if ok_name(n2) else INVALID, critical=crit, scale_inertia1=flag_class(s1),
               scale_inertia2=flag_class(s2), progress=progress_class(a["progress"]),
               # u_max is checked only for the critical-speed map
               u_max=real_class(a["u_max"], lambda f: math.isfinite(f) and f >= MIN_SPEED) if _truth(a["critical"])
               else (INVALID if real_class(a["u_max"], lambda f: True) == INVALID else EITHER))
    also = ("name1", "name2")
    if ok_name(n1) and ok_name(n2):
        # the two variables must set different fields ("b2/l2" sets a2 and b2; "m2" with
        # scale_inertia sets m2 and Iz2); overlapping ones are refused, naming both
        def writes(n, sc):
            if n == "b2/l2":
                return {"a2", "b2"}
            if n == "m2" and _truth(sc):
                return {"m2", "Iz2"}
            return {n}
        if writes(n1, s1) & writes(n2, s2):
            cls["name1"] = cls["name2"] = INVALID
    for k, n, sc in (("scale_inertia1", n1, s1), ("scale_inertia2", n2, s2)):
        if _truth(sc) and ok_name(n) and n != "m2":
            cls[k] = INVALID  # scale_inertia applies to "m2" only
    c1 = _values_class(a["p"], n1, a["values1"], bool(_truth(s1)) and n1 == "m2")
    c2 = _values_class(a["p"], n2, a["values2"], bool(_truth(s2)) and n2 == "m2")
    # a node combines a value of each: the refusal of a node names values1 and values2 together,
    # and two valid lists can still make an invalid node (b2 with a2)
    cls["values1"], cls["values2"] = (c1, c2) if INVALID in (c1, c2) else (EITHER, EITHER)

    def check(g):
        shape = (np.asarray(a["values1"]).size, np.asarray(a["values2"]).size)
        assert g.abscissa.shape == shape and g.status.shape == shape
        ok = g.status == 0
        finite(g.abscissa[ok])
        finite(g.zeta_trailer[ok])
        if _truth(a["critical"]):
            c = g.critical_speed[ok]
            assert np.all((np.isfinite(c) & (c >= MIN_SPEED)) | (c == np.inf)), c  # documented: inf = stable up to u_max
        else:
            assert g.critical_speed is None
        progress_check(a["progress"], shape[0])  # documented: in rows of values1

    expect(hd.grid, a, cls, check, also=also)


def _limit_check(lim):
    assert isinstance(lim, hd.StabilityLimit)
    if lim.stable:  # documented flags of "stable up to u_max"
        assert lim.speed == math.inf and math.isnan(lim.frequency_hz) and lim.kind is None
    else:
        assert lim.kind in ("snaking", "divergence") and MIN_SPEED <= lim.speed <= lim.u_max
        finite((lim.speed, lim.frequency_hz, lim.eigenvalue, lim.u_max))


@covers("stability_limit", "critical_speed")
@fuzz(130)
@given(st.booleans(), st.data())
def test_stability_limit(speed_only, data):
    a = draw_args(data, dict(p=PARAMS, u_max=(st.one_of(st.floats(MIN_SPEED, 300.0), st.sampled_from([MIN_SPEED, 1e6, 1e308])),
                                              WILD_REAL)))
    cls = _cls(p=params_class(a["p"]), u_max=real_class(a["u_max"], lambda f: math.isfinite(f) and f >= MIN_SPEED))
    if speed_only:
        expect(hd.critical_speed, a, cls, real_number(MIN_SPEED, allow_inf=True))
    else:
        expect(hd.stability_limit, a, cls, _limit_check)


@covers("equilibrium_map")
@fuzz(130)
@given(st.data())
def test_equilibrium_map(data):
    a = draw_args(data, dict(
        p=PARAMS, model=MODEL,
        u=(st.one_of(valid_speed, hnp.arrays(np.float64, st.integers(1, 4), elements=st.floats(MIN_SPEED, 60))),
           st.one_of(wild_array((3,), size_bounded=False), junk)),
        delta=(st.one_of(valid_steer, hnp.arrays(np.float64, st.tuples(st.integers(1, 4), st.just(3)), elements=_steer)),
               wild_array((2, 3), size_bounded=False))))
    u, delta = a["u"], a["delta"]
    u_cls = array_class(u, lambda v: v.ndim <= 1 and v.size >= 1 and bool(np.all(np.isfinite(v) & (v >= MIN_SPEED))))
    if isinstance(u, (bool, np.bool_)) and u_cls != INVALID:
        u_cls = EITHER
    d_cls = array_class(delta, lambda v: (v.shape == (3,) or (v.ndim == 2 and v.shape[1] == 3 and v.shape[0] >= 1))
                        and steer_ok(v, (v.shape,)))
    also = ()
    if u_cls != INVALID and d_cls != INVALID:
        nu, nd = np.asarray(u, dtype=float).size, (np.asarray(delta, dtype=float).shape[0] if np.ndim(delta) == 2 else 1)
        if nu != nd and 1 not in (nu, nd):
            u_cls = d_cls = INVALID  # their lengths do not broadcast: the message names both

    def check(em):
        k = em.x.shape[0]
        assert em.x.shape == (k, 4) and em.ok.shape == (k,) and em.alpha.shape == (k, 3)
        finite(em.x[em.ok])
        finite(em.ay[em.ok])
        finite(em.alpha[em.ok])
        assert np.all(np.isnan(em.x[~em.ok])) and np.all(np.isnan(em.ay[~em.ok]))  # documented: NaN where no steady state
        assert not np.any(em.linear_tyres & ~em.ok)

    expect(hd.equilibrium_map, a, _cls(p=params_class(a["p"]), u=u_cls, delta=d_cls, model=choice_class(a["model"], hd.MODELS)),
           check, also=also)


# ================================================================================ responses
INPUT = (st.sampled_from(hd.INPUT_NAMES), st.one_of(junk, st.just("delta")))
OUTPUT = (st.sampled_from(hd.OUTPUT_NAMES), st.one_of(junk, st.just("r3")))
OMEGA = (hnp.arrays(np.float64, st.integers(1, 8), elements=st.one_of(st.floats(1e-3, 1e3), st.floats(TINY, HUGE))),
         wild_array((3,), size_bounded=False))
TIMES = (hnp.arrays(np.float64, st.integers(1, 4), elements=st.one_of(st.floats(0, 10), st.sampled_from([0.0, TINY, 1e4, 1e308]))),
         wild_array((3,), size_bounded=False))
AMPLITUDE = (st.one_of(st.floats(-1, 1), st.just(1.0)), WILD_REAL)
STEP_OVERFLOW = (r"^t\[\d+\] = \S+ s is invalid: the step response is not finite there", r"^t: the step response is not finite")


def _freq_ok(v):
    return v.ndim == 1 and v.size >= 1 and bool(np.all(np.isfinite(v))) and bool(np.all(v > 0))


def _times_ok(v):
    return v.ndim == 1 and v.size >= 1 and bool(np.all(np.isfinite(v))) and bool(np.all(v >= 0))


@covers("frequency_response", "step_response", "analysis.vehicle_step_response", "FrequencyResponse.magnitude_db",
        "FrequencyResponse.phase_deg", "StepResponse.output")
@fuzz(160)
@given(st.sampled_from(["frequency", "step", "vehicle_step"]), st.data())
def test_responses(which, data):
    point = dict(x=optional(STATE), delta=optional(STEER), model=MODEL, input=INPUT)
    output = data.draw(st.one_of(OUTPUT[0], OUTPUT[0], OUTPUT[1]), "output")
    out_cls = _cls(output=choice_class(output, hd.OUTPUT_NAMES))

    def point_cls(a):
        return _cls(p=params_class(a["p"]), u=speed_class(a["u"]), model=choice_class(a["model"], hd.MODELS),
                    x=VALID if a["x"] is None else array_class(a["x"], state_ok),
                    delta=VALID if a["delta"] is None else array_class(a["delta"], steer_ok),
                    input=choice_class(a["input"], hd.INPUT_NAMES))

    if which == "frequency":
        a = draw_args(data, dict(p=PARAMS, u=SPEED, omega=OMEGA, **point))

        def check(fr):
            assert fr.response.shape == (5, np.asarray(a["omega"]).size)
            finite(fr.response)

        fr = expect(hd.frequency_response, a, dict(point_cls(a), omega=array_class(a["omega"], _freq_ok)), check)
        if fr is not None:
            def mag_check(m):  # documented: -inf dB exactly where G is zero (e.g. below the smallest double)
                zero = np.abs(fr.response[hd.OUTPUT_NAMES.index(output)]) == 0
                finite(m[~zero])
                assert np.all(m[zero] == -np.inf)
            expect(fr.magnitude_db, dict(output=output), out_cls, mag_check)
            expect(fr.phase_deg, dict(output=output), out_cls, finite)
    elif which == "step":
        a = draw_args(data, dict(p=PARAMS, u=SPEED, t=TIMES, amplitude=AMPLITUDE, **point))

        def check(sr):
            assert sr.y.shape == (5, np.asarray(a["t"]).size)
            finite(sr.y)

        sr = expect(hd.step_response, a, dict(point_cls(a), t=array_class(a["t"], _times_ok), amplitude=real_class(a["amplitude"])),
                    check, status=STEP_OVERFLOW)
        if sr is not None:
            # its argument is `name`; the message calls it by what it is, the output (test_interop)
            expect(sr.output, dict(name=output), _cls(name=choice_class(output, hd.OUTPUT_NAMES)), finite, also=("output",))
    else:
        a = draw_args(data, dict(p=PARAMS, u=SPEED, t=TIMES, amplitude=AMPLITUDE))

        def check(y):
            assert y.shape == (2, np.asarray(a["t"]).size)
            finite(y)

        expect(hd.analysis.vehicle_step_response, a,
               _cls(p=params_class(a["p"]), u=speed_class(a["u"]), t=array_class(a["t"], _times_ok),
                    amplitude=real_class(a["amplitude"])), check, status=STEP_OVERFLOW)


@functools.lru_cache(maxsize=None)
def _metrics_spec(n):
    return dict(t=(hnp.arrays(np.float64, n, elements=st.floats(0, 10)).map(np.sort), wild_array((n,), size_bounded=False)),
                y=(hnp.arrays(np.float64, n, elements=st.one_of(st.floats(-10, 10), st.sampled_from([0.0, TINY, 1e300]))),
                   wild_array((n,), size_bounded=False)),
                settle=(st.floats(0.001, 0.5), WILD_REAL))


@covers("analysis.step_metrics")
@fuzz(160)
@given(st.integers(1, 30), st.data())
def test_step_metrics(n, data):
    a = draw_args(data, _metrics_spec(n))
    ta = _floats(a["t"])
    t_cls = array_class(a["t"], lambda v: v.ndim == 1 and v.size >= 1 and bool(np.all(np.isfinite(v))) and increasing(v, strict=False)
                        and math.isfinite(float(v[-1]) - float(v[0])))  # documented: a finite span
    y_cls = array_class(a["y"], lambda v: ta is not None and v.shape == ta.shape and bool(np.all(np.isfinite(v))))
    if t_cls == INVALID and y_cls == INVALID and array_class(a["y"], lambda v: bool(np.all(np.isfinite(v)))) != INVALID:
        y_cls = EITHER  # y's shape is judged against t

    def check(m):
        assert set(m) == {"rise_time", "settling_time", "overshoot", "final"}
        finite(m["final"])
        if m["final"] != 0:
            finite(m)
        else:  # documented: no step to measure, the metrics are NaN and final says why
            assert all(math.isnan(m[k]) for k in ("rise_time", "settling_time", "overshoot"))

    expect(hd.analysis.step_metrics, a, _cls(t=t_cls, y=y_cls, settle=real_class(a["settle"], lambda f: 0 < f < 1)), check,
           status=(r"^y is invalid: relative to its final value y\[-1\] = \S+ it overflows a double",))




@covers("analysis.hitch_angle_gain_at_ratio")
@fuzz(80)
@given(st.data())
def test_linear_hitch_angle_gain(data):
    a = draw_args(data, dict(p=PARAMS, u=SPEED, kf=(st.floats(-2, 2), WILD_REAL)))
    expect(hd.analysis.hitch_angle_gain_at_ratio, a, _cls(p=params_class(a["p"]), u=speed_class(a["u"]), kf=real_class(a["kf"])),
           real_number())


