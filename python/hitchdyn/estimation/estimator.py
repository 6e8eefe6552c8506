"""The real-time estimator (the C++ ``hitchdyn::Estimator``) for an :class:`EstimatorSchedule`."""

from __future__ import annotations

from typing import Optional, Tuple

import numpy as np

from .. import _core
from .._model import _float_array
from .._params import _real
from .design import EstimatorSchedule

__all__ = ["Estimator", "ESTIMATOR_GATE"]

#: the default chi-square gate on e' S^-1 e for 1..4 measurements (quantiles at 1 - 1e-4)
ESTIMATOR_GATE: Tuple[float, ...] = tuple(_core.ESTIMATOR_GATE)


def _pack(schedule: EstimatorSchedule):
    ds = schedule.designs
    p, n, m = len(ds), len(schedule.states), len(schedule.measurements)
    ns = 1 << m
    K = np.zeros((p, ns, n, m))
    Si = np.zeros((p, ns, m, m))
    for i, d in enumerate(ds):
        for mask, (Km, Sm) in d.subsets.items():
            K[i, mask], Si[i, mask] = Km, Sm
    S_diag = np.array([np.diag(d.C @ d.P @ d.C.T + d.R) for d in ds])
    return (schedule.speeds, n, m, np.array([d.Ad for d in ds]), np.array([d.Bd for d in ds]),
            np.array([d.C for d in ds]), np.array([d.D for d in ds]), K, Si, S_diag)


class Estimator:
    """The C++ steady-state Kalman filter, one object per vehicle (see ``cpp/include/hitchdyn/estimator.hpp``).

    Each tick predicts with the previous tick's input, rejects non-finite measurements, gates the
    innovation (chi-square, ``gate`` per number of measurements) and corrects with the gain of the
    subset of measurements that remain. Between the schedule's speeds every matrix is interpolated
    linearly. ``gate`` defaults to :data:`ESTIMATOR_GATE`; ``inf`` disables it.
    """

    def __init__(self, schedule: EstimatorSchedule, gate=None) -> None:
        if not isinstance(schedule, EstimatorSchedule):
            raise TypeError(f"schedule must be an EstimatorSchedule, got {type(schedule).__name__}")
        g = np.array(ESTIMATOR_GATE if gate is None else _float_array(gate, "gate"), dtype=float).reshape(-1)
        self.schedule = schedule
        self._c = _core.EstimatorCore(*_pack(schedule), g)
        #: the gate thresholds the core was given (per number of measurements, 1..4)
        self.gate: Tuple[float, ...] = tuple(float(v) for v in g)

    def run(self, y, valid, d, u) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``N`` ticks: measurements ``y`` (N, m) (the schedule's ``measurements``, NaN allowed), valid
        masks (N,), inputs ``d`` (N, 2) = ``[delta_f, delta_r applied]`` [rad], speeds ``u`` (N,) [m/s]
        -> estimates (N, n), statuses (N,), rejected masks (N,). A tick that fails (speed outside the
        schedule, a non-finite input) leaves the estimate as it was and reports its status."""
        Y = np.atleast_2d(_float_array(y, "y"))
        N = Y.shape[0]
        V = np.broadcast_to(_float_array(valid, "valid"), (N,)).copy()
        D = np.broadcast_to(_float_array(d, "d"), (N, 2)).copy()
        U = np.broadcast_to(_float_array(u, "u"), (N,)).copy()
        return self._c.run(Y, V, D, U)

    def update(self, y, valid: int, d, u: float):
        """One tick: ``(x_hat, status, rejected)``."""
        X, S, R = self.run(np.reshape(_float_array(y, "y"), (1, -1)), [valid], np.reshape(_float_array(d, "d"), (1, 2)),
                           [_real(u, "u", "m/s")])
        return X[0], _core.Status(int(S[0])), int(R[0])

    def reset(self, x0=None) -> None:
        """The estimate to zero (or to ``x0``); the next tick corrects without predicting."""
        if x0 is None:
            self._c.reset()
        else:
            self._c.reset_to(_float_array(x0, "x0"))

    @property
    def state(self) -> np.ndarray:
        return self._c.state

    @property
    def nis(self) -> float:
        """The last tick's normalised innovation squared ``e' S^-1 e`` (0 without a measurement)."""
        return self._c.nis
