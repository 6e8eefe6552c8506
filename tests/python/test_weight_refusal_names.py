"""A refused LQR weight is bad input: the error names the weight that broke its bound and the
bound (Q: symmetric positive semi-definite to 1e-10 of its largest entry; R: symmetric positive
definite), not both weights at once."""
import numpy as np
import pytest

import hitchdyn as hd
from hitchdyn import RiccatiError

A = np.array([[0.0, 1.0], [-1.0, -1.0]])
B = np.array([[0.0], [1.0]])
AD, BD = np.eye(2) + 0.01 * A, 0.01 * B


@pytest.mark.parametrize("fn, a, b", [(hd.lqr, A, B), (hd.dlqr, AD, BD)])
def test_an_indefinite_q_is_named_with_its_bound(fn, a, b):
    with pytest.raises(RiccatiError) as e:
        fn(a, b, np.diag([1.0, -1.0]), np.eye(1))
    msg = str(e.value)
    assert "Q" in msg and "1e-10" in msg, msg
    assert "R symmetric" not in msg, msg  # R = I is fine


@pytest.mark.parametrize("fn, a, b", [(hd.lqr, A, B), (hd.dlqr, AD, BD)])
def test_an_indefinite_r_is_named_alone(fn, a, b):
    with pytest.raises(RiccatiError) as e:
        fn(a, b, np.eye(2), -np.eye(1))
    msg = str(e.value)
    assert "R" in msg and "positive definite" in msg, msg
    assert "Q must" not in msg, msg  # Q = I is fine
