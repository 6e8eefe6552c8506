"""The real-time rear-steer controller (C++) and the closed loop with the plant in C++."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Optional, Tuple

import numpy as np

from .. import _core
from .._errors import ParameterError
from .._model import _CLOSED_LOOP_SAMPLE_BYTES, _check_memory, _flag, _float_array, _model, _params, _raise_step_too_long
from .._params import Params, _check_speed, _real
from .design import _finite
from .schedule import GainSchedule

if TYPE_CHECKING:  # pragma: no cover
    import control

__all__ = ["Actuator", "Controller", "ClosedLoopResult", "simulate_closed_loop"]

_MAX_RATIO = 2**31 - 1  # controller ticks per plant step the core counts in (a C int)


class Controller:
    """The C++ real-time rear-steer controller (``hitchdyn::Controller``), one object per vehicle.

    Each :meth:`tick` (sample time ``Ts``) advances the reference vehicle by its exact
    zero-order-hold discretization at the current speed, interpolates the gain schedule and
    returns ``delta_r = K_ff delta_f + K_ref x_ref - K_x x``, clamped to ``|delta_r| <= max_angle``
    and ``|delta_r[k] - delta_r[k-1]| <= max_rate Ts``.

    Fallback: a non-finite measurement or front steer (``Status.FallbackMeasurement``), or a
    speed outside ``[speeds[0], speeds[-1]]`` (``Status.FallbackSpeed``) gives zero rear steer,
    reached at the rate limit: the ordinary front-steered combination the driver knows, with no
    feedback acting on a corrupt measurement or with gains designed for another speed. The
    command is never non-finite.

    The setup refuses (``ValueError`` naming ``speeds[i]``) a schedule speed at which the reference
    vehicle is not stable (an oversteering car at or above its critical speed): its reference
    would diverge and hold the command at its limit. The reference can lose stability only with
    rising speed, so a schedule accepted at its points is stable over its whole range.

    Parameters
    ----------
    p : Params
    schedule : GainSchedule
    Ts : float
        Sample time [s].
    max_angle : float
        Rear-steer angle limit [rad], in (0, pi/2).
    max_rate : float
        Rear-steer rate limit [rad/s].
    """

    def __init__(self, p: Params, schedule: GainSchedule, Ts: float = 1e-3, max_angle: float = _core.ACTUATOR_MAX_ANGLE,
                 max_rate: float = _core.ACTUATOR_MAX_RATE) -> None:
        if not isinstance(schedule, GainSchedule):
            raise TypeError(f"schedule must be a GainSchedule, got {type(schedule).__name__}")
        self.params = p
        self.schedule = schedule
        self._c = _core.ControllerCore(_params(p), schedule.speeds, schedule.Kx, schedule.Kref, schedule.Kff,
                                       _real(Ts, "Ts", "s"), _real(max_angle, "max_angle", "rad"),
                                       _real(max_rate, "max_rate", "rad/s"))

    def __copy__(self) -> "Controller":
        """An independent controller in the same state: nothing of the C++ controller is shared."""
        c = object.__new__(Controller)
        c.__dict__.update(self.__dict__)
        c._c = self._c.__copy__()
        return c

    def __deepcopy__(self, memo) -> "Controller":
        import copy

        c = object.__new__(Controller)
        memo[id(self)] = c
        for k, v in self.__dict__.items():
            c.__dict__[k] = self._c.__copy__() if k == "_c" else copy.deepcopy(v, memo)
        return c

    def tick(self, x, delta_f: float, u: float) -> Tuple[float, "_core.Status"]:
        """One sample: measured ``x`` (4,), front steer [rad], speed [m/s] -> ``(delta_r, status)``.

        Non-finite values are measurements like any other: they give the fallback (see the class)."""
        return self._c.tick(_float_array(x, "x"), _real(delta_f, "delta_f", "rad"), _real(u, "u", "m/s"))

    def reset(self) -> None:
        """Reference state and previous command to zero."""
        self._c.reset()

    def gains(self, u: float) -> Tuple[np.ndarray, np.ndarray, float]:
        """``(K_x, K_ref, K_ff)`` as the C++ controller interpolates them at ``u``."""
        return self._c.gains(_finite(u, "u", "m/s"))

    def to_iosystem(self, *, reset: bool = True, name: Optional[str] = None) -> "control.NonlinearIOSystem":
        """This controller as a discrete python-control ``NonlinearIOSystem`` with ``dt = Ts``.

        States ``v_d`` [m/s], ``r_d`` [rad/s] (the reference state) and ``delta_r_last`` [rad] (the
        last command, which the rate limit starts from); inputs ``v, r, phi, theta`` (the measured
        state, SI units), ``delta_f`` [rad] and ``u`` [m/s]; output ``delta_r`` [rad], the command of
        the tick at that sample (it depends on the inputs of the same sample, as in
        :func:`simulate_closed_loop`). Each sample runs the core's :meth:`tick` on a copy of the
        controller in the given state, so simulations of the system never change this controller,
        nor one another.

        The core's controller cannot be set to an arbitrary state: the system's initial state is
        this controller's state, zero with ``reset=True`` (default, as :func:`simulate_closed_loop`
        resets), and from there it takes only the states its own updates reach. Another state
        raises a ParameterError naming ``x``.
        """
        from .._iosys import controller_iosystem

        return controller_iosystem(self, reset=reset, name=name)

    @property
    def reference_state(self) -> np.ndarray:
        return self._c.reference_state

    @property
    def last_command(self) -> float:
        return self._c.last_command

    @property
    def Ts(self) -> float:
        return self._c.Ts


@dataclass(frozen=True)
class Actuator:
    """The rear-steer actuator of :func:`simulate_closed_loop` (the C++ ``hitchdyn::ActuatorParams``).

    The applied rear steer ``a`` follows the command ``c`` (limited to ``max_angle``) through a
    first-order lag whose rate is limited: ``da/dt = clip((clip(c, +-max_angle) - a) / tau,
    +-max_rate)``, integrated exactly over each plant step.

    Defaults (the C++ ``kActuator*`` constants):

    * ``tau`` = 1 / (2 pi 15 Hz) = 10.6 ms: the first-order lag with the 15 Hz bandwidth that
      "Integrated Control of Active Vehicle Chassis Control Systems" (doctoral thesis, section 5.4.4,
      the active-rear-steer actuator model) states is required for acceptable performance. It is a
      required figure, not a measured one: no measured time constant of a production
      electro-mechanical unit was found, and a slower unit (a few Hz, 30-50 ms) is worth checking.
    * ``max_angle`` = 5 deg: production rear-axle steering travels 1.5-2.8 deg (Porsche 911) up to
      about 10 deg on large cars.
    * ``max_rate`` = 30 deg/s: an assumption (no published rate was found), the +-5 deg range
      swept in a third of a second.

    Parameters
    ----------
    tau : float
        Time constant [s], >= 0 (0: no lag).
    max_angle : float
        Limit of the applied steer [rad], > 0 (``inf``: none).
    max_rate : float
        Limit of its rate [rad/s], > 0 (``inf``: none).
    """

    tau: float = _core.ACTUATOR_TAU
    max_angle: float = _core.ACTUATOR_MAX_ANGLE
    max_rate: float = _core.ACTUATOR_MAX_RATE

    @classmethod
    def ideal(cls) -> "Actuator":
        """No lag and no limits: the applied steer is the command."""
        return cls(0.0, math.inf, math.inf)


@dataclass(frozen=True, eq=False)
class ClosedLoopResult:
    """Output of :func:`simulate_closed_loop` (rows up to an early stop).

    Attributes
    ----------
    t : ndarray (n,)
        Sample times [s] (a copy). If ``crossing_row``, the last row is the hitch-angle crossing
        inside a step and ``t[-1]`` is its time.
    x : ndarray (n, 4)
        Plant states.
    x_ref : ndarray (n, 2)
        Reference states ``[v_d, r_d]`` the controller used (held between ticks).
    delta_r : ndarray (n,)
        The controller's rear-steer command at each sample [rad] (its last tick's output).
    delta_r_applied : ndarray (n,)
        The rear steer the actuator applies at each sample [rad], after the latency, the lag and
        the limits (the plant's input over a step is its mean over the step).
    tick_status : ndarray (n,) of int
        The status of the last tick (``int(hitchdyn.Status.X)`` values).
    plant_status : Status
        Ok, or why the run stopped early (``HitchAngleLimit``, ``StepTooLong``, ...).
    ticks : int
    warnings : int
        Ticks whose status was not Ok.
    t_stop : float
        Time of the last row [s].
    crossing_row : bool
        The last row is the state where ``|theta|`` reached ``theta_limit`` inside a step.
    """

    t: np.ndarray
    x: np.ndarray
    x_ref: np.ndarray
    delta_r: np.ndarray
    delta_r_applied: np.ndarray
    tick_status: np.ndarray
    plant_status: object
    ticks: int
    warnings: int
    t_stop: float
    crossing_row: bool

def loop_grid(t: Any, Ts: float, owner: str) -> Tuple[np.ndarray, float, int]:
    """The time grid of a closed-loop run: t as a float array, its step dt and Ts / dt, a whole
    number in [1, 2^31 - 1] (``owner`` names whose Ts it is in the messages)."""
    t = _float_array(t, "t").reshape(-1)
    if t.size < 2:
        raise ValueError(f"t must hold at least 2 samples, got {t.size}")
    if not np.all(np.isfinite(t)):
        raise ValueError("t must be finite")
    with np.errstate(over="ignore", invalid="ignore"):
        dt = float(t[1] - t[0])
        # uniform to within 1e-6 of the step (and the rounding of the times themselves)
        tol = 1e-6 * abs(dt) + 8.0 * np.finfo(float).eps * float(np.max(np.abs(t)))
        uniform = np.isfinite(dt) and dt > 0 and np.max(np.abs(np.diff(t) - dt)) <= tol
        ratio = Ts / dt if uniform else math.nan
    if not uniform:
        raise ValueError("t must be a uniform, increasing grid (steps equal to within 1e-6 of dt = t[1] - t[0])")
    if math.isfinite(ratio) and ratio > _MAX_RATIO + 0.5:
        raise ParameterError(f"t: its step dt = {dt:g} s is too short for the {owner} Ts = {Ts:g} s: "
                             f"Ts / dt = {ratio:.6g} must be <= {_MAX_RATIO}", field="t", value=dt,
                             bound=f"Ts / dt <= {_MAX_RATIO}")
    r = int(round(ratio)) if math.isfinite(ratio) else 0
    if r < 1 or abs(ratio - r) > 1e-6 * ratio:
        raise ParameterError(f"{owner} Ts = {Ts} s must be a whole multiple of dt = {dt} s (the step of t)",
                             field="t", value=dt, bound="Ts / dt a whole number")
    return t, dt, r


def loop_actuator(actuator: Optional[Actuator], latency: Any) -> Tuple[Actuator, int]:
    """The rear-steer actuator of a closed-loop run (default ``Actuator()``) and its command latency,
    an integer number of controller samples in [0, MAX_LATENCY]."""
    act = Actuator() if actuator is None else actuator
    if not isinstance(act, Actuator):
        raise TypeError(f"actuator must be a hitchdyn.control.Actuator, got {type(actuator).__name__}")
    if isinstance(latency, bool) or not isinstance(latency, (int, np.integer)):
        raise TypeError(f"latency must be an integer number of controller samples, got {type(latency).__name__}")
    latency = int(latency)
    if not 0 <= latency <= _core.MAX_LATENCY:
        raise ValueError(f"latency = {latency} is invalid: must be in [0, {_core.MAX_LATENCY}] controller samples")
    return act, latency



def simulate_closed_loop(p: Params, u: float, controller: Controller, t, delta_f, x0=None, model: str = "nonlinear",
                         theta_limit: float = _core.MAX_HITCH_ANGLE, reset: bool = True, *,
                         actuator: Optional[Actuator] = None, latency: int = 0) -> ClosedLoopResult:
    """Closed loop in C++: plant ``model`` by RK4 at ``dt = t[1] - t[0]``, the controller every ``Ts``,
    its command through ``latency`` samples of delay and the actuator, driver steer ``delta_f``
    (same grid, held over each step).

    The controller is locked for the call (the GIL is released): one controller shared by several
    threads gives each run the result of a serial run, one after the other. ``copy.copy`` gives
    an independent controller for parallel runs.

    Parameters
    ----------
    p : Params
    u : float
        Speed [m/s] (constant).
    controller : Controller
        Its ``Ts`` must be a whole multiple of ``dt``.
    t : array_like (n,)
        Uniform, increasing time grid [s] (steps equal to within 1e-6 of ``dt``).
    delta_f : array_like (n,)
        Front steer [rad].
    x0 : array_like (4,), optional
        Initial state (zero).
    model : {"linear", "nonlinear", "exact"}
    theta_limit : float
        Stop when ``|theta|`` exceeds it [rad].
    reset : bool
        Reset the controller first.
    actuator : Actuator, keyword-only
        The rear-steer actuator (default ``Actuator()``, see there; ``Actuator.ideal()`` for none).
    latency : int, keyword-only
        Controller samples between a command and its arrival at the actuator (0 to
        ``hitchdyn._core.MAX_LATENCY``), as over a bus.

    Returns
    -------
    ClosedLoopResult

    Raises
    ------
    StepTooLongError
        ``dt`` lies outside RK4's stability region for the model at the start. Along the run the
        step is checked too; a run that leaves the region stops with ``Status.StepTooLong``.
    """
    if not isinstance(controller, Controller):
        raise TypeError(f"controller must be a hitchdyn.Controller, got {type(controller).__name__}")
    u = _check_speed(u)
    model = _model(model)
    t, dt, r = loop_grid(t, controller.Ts, "controller")
    df = _float_array(delta_f, "delta_f").reshape(-1)
    if df.shape != t.shape:
        raise ValueError(f"delta_f must have shape {t.shape}, got {df.shape}")
    _check_memory(t.size * _CLOSED_LOOP_SAMPLE_BYTES, "t", t.size, "samples of a closed-loop run")
    x0 = np.zeros(4) if x0 is None else x0  # checked and named by the core
    theta_limit = _real(theta_limit, "theta_limit", "rad")
    act, latency = loop_actuator(actuator, latency)
    d = _core.simulate_closed_loop(_params(p), u, controller._c, x0, dt, r, df, model, theta_limit,
                                   _flag(reset, "reset"), _real(act.tau, "actuator.tau", "s"),
                                   _real(act.max_angle, "actuator.max_angle", "rad"),
                                   _real(act.max_rate, "actuator.max_rate", "rad/s"), latency)
    n = int(d["rows"])
    if d["plant_status"] == _core.Status.StepTooLong and n == 0:
        _raise_step_too_long(dt, d["pole"], d["h_max"])
    tt = t[:n].copy()
    if d["crossing_row"] and n > 0:
        tt[-1] = t[0] + d["t_stop"]
    return ClosedLoopResult(t=tt, x=d["x"], x_ref=d["x_ref"], delta_r=d["delta_r"],
                            delta_r_applied=d["delta_r_applied"], tick_status=d["tick_status"],
                            plant_status=d["plant_status"], ticks=int(d["ticks"]), warnings=int(d["warnings"]),
                            t_stop=float(t[0] + d["t_stop"]), crossing_row=bool(d["crossing_row"]))
