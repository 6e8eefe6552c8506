"""Fuzz: the control analysis tools: limits, the closed-loop critical speed, the loop matrices, the
sampled loop and its margins, the trade-off, and gain-schedule files."""

from __future__ import annotations

import functools
import math

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

import hitchdyn as hd
from hitchdyn import control as hc

from _fuzz_oracle import array_class, covers, EITHER, expect, finite, fuzz, INVALID, real_class, speed_class, VALID
from _fuzz_strategies import _cls, draw_args, junk, optional, SPEED, wild_array, WILD_REAL


@functools.lru_cache(maxsize=None)
def _setup():
    p = hd.nominal()
    return p, hc.design_schedule(p, np.array([20.0, 60.0, 100.0, 140.0]) / 3.6, "full")


LIMIT_FIELD = (st.floats(1e-3, 10.0), WILD_REAL)
KX = (st.one_of(st.just(np.zeros(4)), st.lists(st.floats(-3, 3), min_size=4, max_size=4).map(np.array)), wild_array((4,)))
TS = (st.sampled_from([1e-3, 2e-3, 1e-2]), WILD_REAL)
TAU = (st.sampled_from([0.0, 0.01, 0.05]), WILD_REAL)
LATENCY = (st.integers(0, 3), st.one_of(junk, st.integers(-3, -1), st.integers(11, 50), st.just(1.5), st.just(True)))


def _pos(f):
    return math.isfinite(f) and f > 0


@covers("control.Limits", "Limits.si", "Limits.weights", "Limits.to_dict")
@fuzz(60)
@given(st.data())
def test_limits(data):
    a = draw_args(data, {k: LIMIT_FIELD for k in ("hitch_rate_deg_s", "hitch_angle_deg", "sideslip_m_s",
                                                    "yaw_rate_deg_s", "rear_steer_deg")})
    lim = expect(hc.Limits, a, _cls(**{k: real_class(v, lambda f: math.isfinite(f) and 1e-6 <= f <= 1e6)
                                       for k, v in a.items()}), finite)
    if lim is not None:
        finite(lim.si())
        w, rho = lim.weights()
        assert all(x > 0 for x in w) and rho > 0
        assert set(lim.to_dict()) == set(a)


def _loop_check(M):
    finite(M)
    assert M.shape == (6, 6)


@covers("control.loop_gain", "control.loop_matrix", "control.closed_loop_critical_speed")
@fuzz(30)
@given(st.data())
def test_critical_speed_and_loop(data):
    p, s = _setup()
    a = draw_args(data, dict(u=SPEED))
    expect(lambda u: hc.loop_gain(s, u), a, _cls(u=real_class(a["u"])), finite)
    b = draw_args(data, dict(u=SPEED, Kx=KX))
    expect(lambda u, Kx: hc.loop_matrix(p, u, Kx), b,
           _cls(u=speed_class(b["u"]), Kx=array_class(b["Kx"], lambda v: v.shape == (4,) and bool(np.all(np.isfinite(v))))),
           _loop_check)
    c = draw_args(data, dict(u_max=(st.floats(60.0, 90.0), WILD_REAL), u_min=optional((st.floats(0.5, 10.0), WILD_REAL))))
    kw = {k: v for k, v in c.items() if not (k == "u_min" and v is None)}
    # the scan visits (u_max - u_min) / step speeds, at most 1e5 (step 2 m/s here)
    ok_max = real_class(c["u_max"], lambda f: math.isfinite(f) and hd.MIN_SPEED <= f <= 2e5)
    if ok_max == VALID and isinstance(c["u_max"], float) and c["u_max"] > 1.9e5:
        ok_max = EITHER
    expect(lambda **k: hc.closed_loop_critical_speed(p, s, step=2.0, **k), kw,
           _cls(u_max=ok_max, u_min=VALID if c["u_min"] is None else real_class(c["u_min"], lambda f: math.isfinite(f) and f >= hd.MIN_SPEED)),
           lambda uc: uc > 0 or math.isinf(uc), also=("u_max", "u_min"))


@covers("control.actuator_defaults", "GainSchedule.save", "GainSchedule.load", "GainSchedule.to_c_header")
@fuzz(20)
@given(st.data())
def test_schedule_files(data):
    import pathlib
    import tempfile

    p, s = _setup()
    finite(hc.actuator_defaults())
    d = pathlib.Path(tempfile.mkdtemp(prefix="hd_sched_"))
    s.save(d / "s.json")
    t = hc.GainSchedule.load(d / "s.json")
    assert np.array_equal(t.Kx, s.Kx)
    text = data.draw(st.one_of(st.text(max_size=40), st.just('{"format": "hitchdyn-gain-schedule"}'),
                               st.just('{"format": "hitchdyn-gain-schedule", "scheme": "full", "speeds": [1, 2], '
                                       '"Kx": [[0, 0, 0, 0]], "Kref": [[0, 0]], "Kff": [0]}')), "text")
    (d / "bad.json").write_text(text)
    expect(hc.GainSchedule.load, dict(path=d / "bad.json"), _cls(path=INVALID), lambda g: None, also=("format", "schedule", "gains"))
    a = draw_args(data, dict(name=(st.sampled_from(["hd_schedule", "sched"]), st.one_of(junk, st.just("1bad"), st.just("a b"))),
                             Ts=TS, max_angle=(st.floats(0.01, 1.0), WILD_REAL), max_rate=(st.floats(0.1, 5.0), WILD_REAL)))
    expect(lambda **k: s.to_c_header(d / "s.h", **k), a,
           _cls(name=VALID if a["name"] in ("hd_schedule", "sched") else INVALID, Ts=real_class(a["Ts"]),
                max_angle=real_class(a["max_angle"]), max_rate=real_class(a["max_rate"])), lambda r: None)


@functools.lru_cache(maxsize=None)
def _estimator_schedule():
    from hitchdyn.estimation import ProcessNoise, default_sensors, design_schedule

    return design_schedule(hd.nominal(), np.array([80.0, 120.0]) / 3.6, default_sensors(),
                           ProcessNoise(car_force=200.0, trailer_force=150.0, force_walk=20.0))


def _c_identifier(name) -> bool:
    return isinstance(name, str) and name.isidentifier() and name.isascii()


@covers("EstimatorSchedule.to_c_header")
@fuzz(20)
@given(st.data())
def test_estimator_schedule_to_c_header(data):
    import pathlib
    import tempfile

    s = _estimator_schedule()
    d = pathlib.Path(tempfile.mkdtemp(prefix="hd_est_"))
    a = draw_args(data, dict(name=(st.sampled_from(["hd_estimator_schedule", "est"]),
                                   st.one_of(junk, st.just("1bad"), st.just("a b"), st.just("é"))),
                             params=(st.sampled_from([None, hd.nominal()]), junk)))
    def written(_):
        assert f"{a['name']}[" in (d / "e.h").read_text()

    expect(lambda **k: s.to_c_header(d / "e.h", **k), a,
           _cls(name=VALID if _c_identifier(a["name"]) else INVALID,
                params=VALID if a["params"] is None or isinstance(a["params"], hd.Params) else INVALID), written)
