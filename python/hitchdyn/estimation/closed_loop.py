"""The closed loop on measurements, in C++: plant -> sensors -> estimator -> controller -> actuator."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from .. import _core
from .._errors import ParameterError
from .._model import _float_array, _model, _params
from .._params import Params, _check_speed, _real
from ..control.controller import Actuator, loop_actuator, loop_grid
from ..control.schedule import GainSchedule
from .design import EstimatorSchedule
from .estimator import Estimator
from .sensors import SENSOR_NAMES, Sensors

__all__ = ["EstimatedLoopResult", "simulate_closed_loop_estimated"]


@dataclass(frozen=True, eq=False)
class EstimatedLoopResult:
    """A run of :func:`simulate_closed_loop_estimated` (rows at the plant's steps ``t``).

    ``x`` the true state and ``x_hat`` the estimate the last tick used (n, 4); ``y`` the measurements
    held at each tick (n, 7, channels of ``SENSOR_NAMES``) and ``valid`` the sensors' masks; the
    commanded and applied rear steer; the controller's and the estimator's status of the last tick;
    ``plant_status`` why the run stopped early (``Ok`` if it did not); ``t_stop`` the time of the last
    row [s]; ``crossing_row``: the last row is the state where ``|theta|`` reached the model's
    hitch-angle limit inside a step (an RK4 stage of the step passed it), at ``t[-1] = t_stop``, as
    in :func:`hitchdyn.control.simulate_closed_loop`."""

    t: np.ndarray
    x: np.ndarray
    x_hat: np.ndarray
    y: np.ndarray
    valid: np.ndarray
    delta_r: np.ndarray
    delta_r_applied: np.ndarray
    tick_status: np.ndarray
    estimator_status: np.ndarray
    plant_status: "_core.Status"
    warnings: int
    t_stop: float
    crossing_row: bool


def simulate_closed_loop_estimated(p: Params, u: float, gains: GainSchedule, sensors: Sensors, estimator: Estimator, t,
                                   delta_f, x0=None, model: str = "nonlinear", *, actuator: Optional[Actuator] = None,
                                   latency: int = 0, max_angle: float = _core.ACTUATOR_MAX_ANGLE,
                                   max_rate: float = _core.ACTUATOR_MAX_RATE) -> EstimatedLoopResult:
    """The controller of ``gains`` on the estimate of ``estimator`` from the measurements of
    ``sensors`` (the chain of ``cpp/include/hitchdyn/closed_loop_estimated.hpp``). The controller's
    sample time is the sensors' ``Ts``, a whole multiple of ``dt = t[1] - t[0]``. The sensors and
    the estimator are copied and reset for the run (the objects given are not advanced)."""
    if not isinstance(gains, GainSchedule):
        raise TypeError(f"gains must be a GainSchedule, got {type(gains).__name__}")
    if not isinstance(sensors, Sensors):
        raise TypeError(f"sensors must be a hitchdyn.estimation.Sensors, got {type(sensors).__name__}")
    if not isinstance(estimator, Estimator):
        raise TypeError(f"estimator must be a hitchdyn.estimation.Estimator, got {type(estimator).__name__}")
    u = _check_speed(u)
    t, dt, ratio = loop_grid(t, sensors.Ts, "sensors")
    if abs(estimator.schedule.Ts - sensors.Ts) > 1e-9 * sensors.Ts:
        raise ParameterError(f"the estimator's Ts = {estimator.schedule.Ts:g} s must be the sensors' Ts = {sensors.Ts:g} s",
                             field="estimator", value=estimator.schedule.Ts, bound=f"{sensors.Ts:g} s")
    meas = [SENSOR_NAMES.index(c) for c in estimator.schedule.measurements]
    for c in estimator.schedule.measurements:
        if not sensors.sensors.specs[c].enabled:
            raise ParameterError(f"the estimator measures {c}, which the sensor set does not enable", field="sensors",
                                 value=c, bound="the estimator's measurements enabled")
    for c in ("front_steer", "rear_steer", "speed"):
        if not sensors.sensors.specs[c].enabled:
            raise ParameterError(f"the closed loop needs the {c} sensor enabled", field="sensors", value=c, bound="enabled")
    act, latency = loop_actuator(actuator, latency)
    df = _float_array(delta_f, "delta_f").reshape(-1)
    if df.size != t.size:
        raise ValueError(f"delta_f must have {t.size} samples (one per t), got {df.size}")
    x0 = np.zeros(4) if x0 is None else _float_array(x0, "x0")
    r = _core.simulate_closed_loop_estimated(
        _params(p), u, sensors._c, estimator._c, np.array(meas, float), gains.speeds, gains.Kx, gains.Kref, gains.Kff,
        _real(max_angle, "max_angle", "rad"), _real(max_rate, "max_rate", "rad/s"), x0, dt, ratio, df,
        _model(model), act.tau, act.max_angle, act.max_rate, latency)
    k = int(r["rows"])
    tt = t[:k].copy()
    if r["crossing_row"] and k > 0:
        tt[-1] = t[0] + r["t_stop"]
    return EstimatedLoopResult(t=tt, x=r["x"], x_hat=r["x_hat"], y=r["y"], valid=r["valid"], delta_r=r["delta_r"],
                               delta_r_applied=r["delta_r_applied"], tick_status=r["tick_status"],
                               estimator_status=r["estimator_status"], plant_status=_core.Status(int(r["plant_status"])),
                               warnings=int(r["warnings"]), t_stop=float(t[0] + r["t_stop"]),
                               crossing_row=bool(r["crossing_row"]))
