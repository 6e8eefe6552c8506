"""Hypothesis strategies of the fuzz harness: any double, junk of every type, wild arrays, valid parameter
sets, speeds, states and steers, and the drawing of a call's arguments (a few corrupted)."""

from __future__ import annotations

import functools
import math
import sys

import numpy as np
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import hitchdyn as hd
from hitchdyn import FIELDS, MAX_HITCH_ANGLE, MIN_SPEED, Params

from _fuzz_oracle import HUGE, INVALID, MAX_STEER, TINY, VALID

# ================================================================================ strategies
SPECIAL = (math.nan, math.inf, -math.inf, 0.0, -0.0, TINY, -TINY, sys.float_info.min, 1e-300, 1e308, -1e308,
           HUGE, -HUGE, 0.5, math.nextafter(0.5, 0.0), 1.0, -1.0, 10.0, 1e6)
any_float = st.one_of(st.sampled_from(SPECIAL), st.floats(width=64))
finite_float = st.one_of(st.sampled_from([0.0, -0.0, TINY, -TINY, 1e-300, 1e308, -1e308, HUGE]),
                         st.floats(allow_nan=False, allow_infinity=False))


def _obj_array(items):
    a = np.empty(len(items), dtype=object)
    for i, v in enumerate(items):
        a[i] = v
    return a


junk = st.one_of(
    st.none(), st.booleans(), st.text(max_size=3), st.sampled_from(["", "1.5", "nan", "linear", "x", "m1"]),
    st.complex_numbers(max_magnitude=1e3), st.integers(-(10 ** 400), 10 ** 400), st.binary(max_size=2),
    st.builds(object), st.just(np.array(1.0)), st.just([1.0]), st.just({}), st.just(np.float32(2.0)),
    st.just(np.int64(3)), st.just(np.bool_(True)), st.just(Ellipsis))


@functools.lru_cache(maxsize=None)
def wild_array(shape, size_bounded=True):
    """Anything an array argument of this shape might be passed instead (one strategy per shape:
    building strategies inside a test is what makes hypothesis slow)."""
    n = int(np.prod(shape))
    options = [
        hnp.arrays(np.float64, shape, elements=any_float),
        hnp.arrays(np.float64, hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=5), elements=any_float),
        any_float,
        st.lists(any_float, max_size=6),
        hnp.arrays(np.complex128, shape, elements=st.complex_numbers(max_magnitude=10)),
        hnp.arrays(np.bool_, shape),
        hnp.arrays(np.int64, shape, elements=st.integers(-3, 3)),
        hnp.arrays(np.float32, shape, elements=st.floats(-2, 2, width=32)),
        hnp.arrays("<U3", shape),
        st.lists(st.one_of(st.floats(-1, 1), junk), min_size=n, max_size=n).map(_obj_array),
        junk,
    ]
    if size_bounded:  # sizes the API bounds: a huge array must be refused by its shape, fast
        options.append(st.sampled_from([(10 ** 6,), (1000, 1000), (2, 10 ** 5)]).map(np.zeros))
    return st.one_of(*options)


def _readonly(a):
    b = a.copy()
    b.setflags(write=False)
    return b


#: The same numbers passed in the ways a caller might: array, list, read-only, strided, big-endian.
PRESENTATIONS = (lambda a: a, lambda a: a.tolist(), _readonly,
                 lambda a: np.repeat(a, 2, axis=-1)[..., ::2] if a.ndim else a, lambda a: a.astype(">f8"))


def presented(strategy):
    """Arrays from ``strategy`` in one of the PRESENTATIONS."""
    return st.tuples(strategy, st.sampled_from(PRESENTATIONS)).map(lambda ap: ap[1](np.asarray(ap[0], dtype=float)))


_PRESETS = tuple(hd.presets().values())
_preset = st.sampled_from(_PRESETS)
_plausible = st.tuples(st.floats(700, 4000), st.floats(0.8, 3), st.floats(0.7, 2.2), st.floats(0.8, 2.5), st.floats(0.3, 2),
                       st.floats(100, 5000), st.floats(0.3, 4), st.floats(1, 7), st.floats(-0.3, 0.8), st.floats(2e4, 4e5),
                       st.floats(2e4, 4e5), st.floats(1e4, 4e5))
_scales = st.tuples(st.lists(st.floats(-6, 6), min_size=11, max_size=11), st.floats(-1, 2, exclude_min=True))
_extreme = st.tuples(st.lists(st.floats(TINY, HUGE), min_size=11, max_size=11), st.floats(0, 1), st.floats(TINY, HUGE),
                     st.booleans())


def _from_plausible(v):  # the ranges of test_reliability
    m1, iz1, a1, b1, cb, m2, iz2, a2, f2, cf, cr, ct = v
    return Params(m1=m1, Iz1=m1 * iz1, a1=a1, b1=b1, c=b1 + cb, m2=m2, Iz2=m2 * iz2, a2=a2, b2=a2 * f2, Cf=cf, Cr=cr, Ct=ct)


_OTHER = [k for k in FIELDS if k != "b2"]


def _from_scales(v):  # nominal with each field scaled by 1e-6 .. 1e6, b2 from -a2 (excluded) to 2 a2
    exps, f2 = v
    d = hd.nominal().to_dict()
    for k, e in zip(_OTHER, exps):
        d[k] *= 10.0 ** e
    d["b2"] = d["a2"] * f2
    if not d["a2"] + d["b2"] > 0:
        d["b2"] = d["a2"] * 1e-3
    return Params(**d)


def _from_extreme(v):  # each field anywhere in (0, max double], b2 anywhere above -a2
    values, frac, big, positive = v
    d = dict(zip(_OTHER, values))
    d["b2"] = big if positive else -d["a2"] * frac
    if not d["a2"] + d["b2"] > 0:
        d["b2"] = math.nextafter(-d["a2"], math.inf)
    return Params(**d)


def valid_params():
    """Valid parameter sets, from the presets through plausible ones to extreme-but-valid ratios."""
    return _VALID_PARAMS


_VALID_PARAMS = st.one_of(_preset, _plausible.map(_from_plausible), _scales.map(_from_scales), _extreme.map(_from_extreme))


wild_params = st.one_of(junk, st.just(hd.nominal().to_dict()), st.just(hd.nominal()._c))
PARAMS = (valid_params(), wild_params)

valid_speed = st.one_of(st.floats(MIN_SPEED, 60.0), st.floats(1.0, 40.0), st.floats(MIN_SPEED, HUGE),
                        st.sampled_from([MIN_SPEED, 1e308, HUGE, 30, np.float64(20.0), np.float32(20.0), np.int32(20)]))
wild_speed = st.one_of(any_float, junk, st.just(np.array(20.0)))
SPEED = (valid_speed, wild_speed)

_theta = st.one_of(st.floats(-1.2, 1.2), st.floats(-MAX_HITCH_ANGLE, MAX_HITCH_ANGLE, exclude_min=True, exclude_max=True),
                   st.sampled_from([math.nextafter(MAX_HITCH_ANGLE, 0.0), -math.nextafter(MAX_HITCH_ANGLE, 0.0), -0.0, TINY]))
_rate = st.one_of(st.floats(-50, 50), st.floats(-5, 5), st.floats(-1, 1), finite_float)
valid_state = presented(st.tuples(_rate, _rate, _rate, _theta))
STATE = (valid_state, wild_array((4,)))

_steer = st.one_of(st.floats(-0.3, 0.3), st.floats(-MAX_STEER, MAX_STEER, exclude_min=True, exclude_max=True),
                   st.sampled_from([math.nextafter(MAX_STEER, 0.0), -0.0, TINY, 0.0]))
valid_steer = presented(st.tuples(_steer, _steer, _steer))
STEER = (valid_steer, wild_array((3,)))

MODEL = (st.sampled_from(hd.MODELS), st.one_of(junk, st.just(np.array(["linear", "exact"])), st.just("Linear")))
WILD_REAL = st.one_of(any_float, junk)
LABEL = (st.sampled_from(["vehicle", "trailer"]), st.one_of(junk, st.just("Vehicle"), st.just(["trailer"])))


def optional(pair):
    """An optional argument: None is valid too."""
    return (st.one_of(st.none(), pair[0]), pair[1])


@functools.lru_cache(maxsize=None)
def _counts(clean):
    return st.sampled_from((0,) * clean + (1, 1, 2, 3))


@functools.lru_cache(maxsize=None)
def _orders(names):
    return st.permutations(names)


def draw_args(data, spec, clean=3):
    """The arguments of one call. ``spec`` maps each name to (valid, wild) strategies; an example
    corrupts none (``clean`` in ``clean + 4``), one, two or three of them, chosen at random (a draw
    from ``wild``, which may happen to be valid: the oracle judges the value, not its origin)."""
    names = tuple(spec)
    k = data.draw(_counts(clean), label="corrupted")
    bad = set(data.draw(_orders(names), label="order")[:k]) if k else set()
    return {n: data.draw(spec[n][1] if n in bad else spec[n][0], label=n) for n in names}


def _cls(**classes):
    return classes



@functools.lru_cache(maxsize=None)
def _square(n, el=None):
    return hnp.arrays(np.float64, (n, n), elements=st.one_of(st.floats(-1e3, 1e3), finite_float) if el is None else el)


FLAG = (st.booleans(), st.sampled_from([np.array([1, 0]), np.array([True, True]), "yes"]))


# ================================================================================ the progress keyword
class ProgressLog:
    """A ``progress`` callable that records its reports, to check them after an accepted call."""

    def __init__(self):
        self.calls = []

    def __call__(self, done, total):
        self.calls.append((done, total))

    def __repr__(self):
        return f"ProgressLog({self.calls!r:.80})"


def progress_check(progress, total):
    """An accepted call's reports to a ProgressLog: (done, total) with done rising to total (documented)."""
    if not isinstance(progress, ProgressLog):
        return
    calls = progress.calls
    assert calls, "progress: a callable was never called"
    assert all(t == total for _, t in calls), f"progress: total must be {total}, got {calls!r:.200}"
    done = [d for d, _ in calls]
    assert all(0 < a < b for a, b in zip(done, done[1:])) and done[0] > 0, f"progress: not rising: {done!r:.200}"
    assert done[-1] == total, f"progress: the last report must be ({total}, {total}), got {calls[-1]}"


def progress_class(v):
    """The keyword's documented values: None, a bool or a callable."""
    return VALID if v is None or isinstance(v, bool) or callable(v) else INVALID


#: (valid, wild) values of ``progress``: None, False, True (a bar when tqdm is installed: silent in the
#: harness, whose calls are short) or a recorder; junk of every type (a bool or None drawn there is valid).
PROGRESS = (st.one_of(st.sampled_from([None, False, True]), st.builds(ProgressLog)),
            st.one_of(junk, st.sampled_from([np.bool_(False), 0, 1, "tqdm", [print]])))
