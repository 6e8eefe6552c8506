"""Fuzz: the robustness study's inputs: the sampling distribution, the vectorized critical speeds, and
montecarlo's arguments."""

from __future__ import annotations

import functools
import math

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

import hitchdyn as hd
from hitchdyn import _core
from hitchdyn import robustness as rb
from hitchdyn.control import design_schedule

from _fuzz_oracle import covers, EITHER, expect, fuzz, INVALID, real_class, VALID
from _fuzz_strategies import _cls, draw_args, junk, PROGRESS, progress_class, WILD_REAL

#: The bounds of each range, from docs/robustness.md (low, high, the low end strict).
BOUNDS = {"mass_ratio": (0.0, 10.0, True), "radius_of_gyration": (0.0, 20.0, True), "nose_load": (-0.5, 0.5, False),
          "trailer_tyre": (0.0, 10.0, True), "car_tyre": (0.0, 10.0, True), "speed": (_core.MIN_SPEED, 100.0, False)}


def _pair_valid(lo_b, hi_b):
    x = st.floats(lo_b, hi_b, exclude_min=True)
    return st.tuples(x, x).map(lambda t: (min(t), max(t)))


_pair_wild = st.one_of(st.tuples(WILD_REAL, WILD_REAL), st.tuples(st.floats(-20, 120), st.floats(-20, 120)), junk,
                       st.lists(st.floats(0.1, 1.0), max_size=3), st.tuples(st.floats(0.2, 0.5)))
SPEC = {k: (_pair_valid(lo, hi), _pair_wild) for k, (lo, hi, _) in BOUNDS.items()}


def _pair_class(v, name):
    lo_b, hi_b, strict = BOUNDS[name]
    if not isinstance(v, (tuple, list, np.ndarray)) or np.ndim(v) != 1 or len(v) != 2:
        return INVALID
    ok = [real_class(x) for x in v]
    if INVALID in ok:
        return INVALID
    if EITHER in ok:
        return EITHER
    lo, hi = float(v[0]), float(v[1])
    good = lo <= hi and (lo > lo_b if strict else lo >= lo_b) and hi <= hi_b
    return VALID if good else INVALID


@covers("robustness.Distribution")
@fuzz(80)
@given(st.data())
def test_distribution(data):
    a = draw_args(data, SPEC)

    def check(d):
        for k in BOUNDS:
            lo, hi = getattr(d, k)
            assert isinstance(lo, float) and isinstance(hi, float) and math.isfinite(lo) and lo <= hi

    expect(rb.Distribution, a, _cls(**{k: _pair_class(v, k) for k, v in a.items()}), check)


@functools.lru_cache(maxsize=None)
def _setup():
    p = hd.nominal()
    return p, design_schedule(p, np.array([40.0, 90.0, 140.0]) / 3.6, "full")


_row = st.tuples(*(st.floats(0.5, 2.0) for _ in hd.FIELDS)).map(np.array)


@covers("robustness.critical_speeds")
@fuzz(15)
@given(st.data())
def test_critical_speeds(data):
    p, s = _setup()
    nom = np.array(list(p.to_dict().values()))
    scale = data.draw(st.one_of(st.lists(_row, min_size=1, max_size=3).map(np.array),
                                st.just(np.ones((1, 11))), st.just(np.full((1, 12), np.nan)),
                                st.just(-np.ones((2, 12)))), label="scale")
    P = nom * scale if scale.shape[1] == 12 else scale
    ok = P.shape[1] == 12 and np.all(np.isfinite(P)) and np.all(P > 0)
    sched = data.draw(st.sampled_from([None, s]), label="schedule")

    def check(cs):
        assert cs.shape == (P.shape[0],)
        assert np.all((cs > 0) & ~np.isnan(cs))

    expect(lambda P: rb.critical_speeds(P, sched, design_params=p, step=2.0), dict(P=P),
           _cls(P=VALID if ok else INVALID), check)


@covers("robustness.montecarlo")
@fuzz(25)
@given(st.data())
def test_montecarlo_refusals(data):
    # every argument check comes before any case runs: the drawn calls are refused (valid draws of the
    # other arguments are kept small), and a refusal names its argument
    p, s = _setup()
    a = draw_args(data, dict(n=(st.integers(1, 2), st.one_of(st.integers(-5, 0), junk, st.just(10 ** 8))),
                             seed=(st.integers(0, 2 ** 64), st.one_of(st.integers(-5, -1), junk)),
                             manoeuvre=(st.sampled_from(rb.MANOEUVRES), st.one_of(junk, st.just("Step"))),
                             road=(st.sampled_from(rb.ROADS), st.one_of(junk, st.just("ice"))),
                             chunk_size=(st.integers(1, 4), st.one_of(st.integers(-3, 0), junk)),
                             progress=PROGRESS), clean=0)

    def cls_int(v, low, high):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
            return INVALID
        return VALID if low <= int(v) <= high else INVALID

    classes = _cls(n=cls_int(a["n"], 1, 10 ** 7), seed=cls_int(a["seed"], 0, 2 ** 128),
                   manoeuvre=VALID if isinstance(a["manoeuvre"], str) and a["manoeuvre"] in rb.MANOEUVRES else INVALID,
                   road=VALID if isinstance(a["road"], str) and a["road"] in rb.ROADS else INVALID,
                   chunk_size=cls_int(a["chunk_size"], 1, 10 ** 6), progress=progress_class(a["progress"]))
    if all(c == VALID for c in classes.values()):
        return  # a valid call runs cases: montecarlo's results are tested in tests/python/test_robustness.py
    expect(lambda **k: rb.montecarlo(p, s, **k), a, classes, lambda r: None)
