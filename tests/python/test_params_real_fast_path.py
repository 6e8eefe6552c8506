"""The scalar argument checks' fast path (hitchdyn._params._real and _check_speed: exact float and
int skip the abstract-base-class test) gives, for every kind of argument, the same value and type,
or the same exception with the same message, as the plain isinstance check it shortcuts."""

import decimal
import fractions
import math
import numbers

import numpy as np
import pytest

import hitchdyn as hd
from hitchdyn import _params
from hitchdyn._errors import ParameterError


def plain_real(v, name, unit=""):
    """The check without the fast path: the behaviour the fast path must keep."""
    if isinstance(v, bool) or not isinstance(v, numbers.Real):
        raise TypeError(f"{name} must be a real number{f' [{unit}]' if unit else ''}, got {type(v).__name__}")
    try:
        return float(v)
    except OverflowError:
        raise ParameterError(f"{name} = {_params._short(v)} is invalid: beyond the range of a double, must be finite",
                             field=name, value=v, bound="finite") from None


class MyFloat(float):
    pass


class MyInt(int):
    pass


VALUES = [1.5, -0.0, math.nan, math.inf, -math.inf, 0, 3, -7, MyFloat(2.25), MyInt(4), True, False,
          10**400, -(10**400), np.float64(2.5), np.float32(1.25), np.int64(7), np.bool_(True),
          fractions.Fraction(1, 3), decimal.Decimal("1.5"), "20", None, 1 + 0j, [1.0]]


def outcome(f, v):
    try:
        r = f(v)
    except (TypeError, ParameterError) as e:
        return ("raise", type(e), str(e), getattr(e, "field", None), getattr(e, "bound", None))
    return ("value", type(r), "nan" if math.isnan(r) else r, math.copysign(1.0, r))


@pytest.mark.parametrize("v", VALUES, ids=[f"{type(v).__name__}-{i}" for i, v in enumerate(VALUES)])
def test_fast_path_changes_no_outcome(v):
    assert outcome(lambda a: _params._real(a, "u", "m/s"), v) == outcome(lambda a: plain_real(a, "u", "m/s"), v)
    assert outcome(lambda a: _params._check_speed(a), v) == outcome(lambda a: plain_real(a, "u", "m/s"), v)
    assert outcome(lambda a: _params._real(a, "dt"), v) == outcome(lambda a: plain_real(a, "dt"), v)


def test_a_bool_speed_is_still_refused_and_an_int_accepted():
    p = hd.nominal()
    with pytest.raises(TypeError, match=r"^u must be a real number \[m/s\], got bool$"):
        hd.linear_model(p, True)
    A_int, _ = hd.linear_model(p, 25)
    A_float, _ = hd.linear_model(p, 25.0)
    assert np.array_equal(A_int, A_float)
    assert type(_params._check_speed(25)) is float
