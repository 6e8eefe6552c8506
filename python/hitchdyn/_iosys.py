"""The plant and the controller as python-control input/output systems.

:func:`to_iosystem` wraps the core's model as a ``control.NonlinearIOSystem``: continuous, with the
core's derivatives as its update function, or discrete with one RK4 step of the core per sample.
:meth:`hitchdyn.Controller.to_iosystem` wraps the real-time controller as a discrete system
(:func:`controller_iosystem`). Both keep SI units: states ``v`` [m/s], ``r`` [rad/s], ``phi``
[rad/s], ``theta`` [rad]; steer angles [rad]; speed [m/s].

python-control cannot interconnect a continuous plant with a discrete controller, so a closed loop
uses the discrete plant at the controller's sample time.
"""

from __future__ import annotations

import copy
import math
from collections import OrderedDict
from typing import TYPE_CHECKING, Any, Callable, Dict, Optional, Tuple

import numpy as np

from . import _core
from ._errors import HitchdynError, ParameterError, StepTooLongError
from ._model import INPUT_NAMES, MAX_HITCH_ANGLE, MODELS, STATE_NAMES, _params
from ._params import Params, _check_speed, _real

if TYPE_CHECKING:  # pragma: no cover
    import control

    from .control.controller import Controller

__all__ = ["to_iosystem", "controller_iosystem", "CONTROLLER_STATE_NAMES", "CONTROLLER_INPUT_NAMES"]

#: States of the discrete controller system: the reference state [m/s, rad/s] and the last command [rad].
CONTROLLER_STATE_NAMES = ("v_d", "r_d", "delta_r_last")
#: Inputs of the discrete controller system: the measured state, the driver's front steer [rad], the speed [m/s].
CONTROLLER_INPUT_NAMES = STATE_NAMES + ("delta_f", "u")

_CACHE = 256  # controller states kept for the lookups of one simulation (python-control asks a state several times)


def _check_model(model: Any) -> str:
    if not isinstance(model, str) or model not in MODELS:
        raise ParameterError(f"model = {model!r} is invalid: must be one of {', '.join(map(repr, MODELS))}",
                             field="model", value=model, bound=f"one of {', '.join(MODELS)}")
    return model


def _check_dt(dt: Any) -> Optional[float]:
    if dt is None:
        return None
    d = _real(dt, "dt", "s")
    if not (math.isfinite(d) and d > 0.0):
        raise ParameterError(f"dt = {d!r} s is invalid: must be finite and > 0 s (or None for the continuous system)",
                             field="dt", value=d, bound="> 0 s, finite")
    return d


def _check_name(name: Any) -> Optional[str]:
    """A python-control system name: None (the default) or a non-empty string without a '.'."""
    if name is not None and not isinstance(name, str):
        raise TypeError(f"name must be a string or None, got {type(name).__name__}")
    if name is not None and (not name or "." in name):
        raise ParameterError(f"name = {name!r:.40} is invalid: a python-control system name must be non-empty and "
                             "hold no '.'", field="name", value=name, bound="non-empty, no '.'")
    return name


def _limiting_pole(A: np.ndarray) -> complex:
    """The eigenvalue of ``A`` whose RK4 step bound is the shortest (the one that sets ``rk4_max_step(A)``)."""
    best, pole = math.inf, complex("nan")
    for lam in np.linalg.eigvals(A):
        block = np.array([[lam.real, abs(lam.imag)], [-abs(lam.imag), lam.real]])  # eigenvalues lam, conj(lam)
        h = _core.rk4_max_step(block)
        if h < best:
            best, pole = h, complex(lam)
    return pole


def to_iosystem(p: Params, u: float, model: str = "nonlinear", dt: Optional[float] = None, *,
                name: Optional[str] = None) -> "control.NonlinearIOSystem":
    """The car-trailer plant as a python-control ``NonlinearIOSystem``.

    Parameters
    ----------
    p : Params
    u : float
        Forward speed [m/s] (a parameter of the system, not an input).
    model : {"nonlinear", "linear", "exact"}
    dt : float, optional
        ``None`` (default): the continuous system, ``x_dot = f(x, delta)`` with
        :func:`hitchdyn.derivatives` as its update function. A sample time [s]: the discrete system
        whose update is one RK4 step of the core over ``dt`` with the input held, as in
        :func:`hitchdyn.simulate`.
    name : str, optional
        The system's name in python-control (default ``"trailer_plant"``).

    Returns
    -------
    control.NonlinearIOSystem
        States and outputs ``v`` [m/s], ``r`` [rad/s], ``phi`` [rad/s], ``theta`` [rad] (the output is
        the state); inputs ``delta_f``, ``delta_r``, ``delta_t`` [rad].

    Raises
    ------
    ParameterError
        ``u``, ``model`` or ``dt`` out of bounds (naming the argument).
    StepTooLongError
        ``dt`` lies outside RK4's stability region for the model at rest (``pole``, ``h_max``).

    Notes
    -----
    The discrete update runs one RK4 step by a call of the core's simulation on the grid
    ``[0, dt]`` (the core has no single-step call in Python); each such call also checks the step
    against RK4's stability region at the current state (a linearization and its eigenvalues), so
    a step costs about 45 us from Python, where the continuous system's derivative costs about 4 us. A step
    the core refuses (the hitch angle past its limit, a step too long at the current state, a
    non-finite state) raises a :class:`HitchdynError` naming the status, so python-control never
    receives a state the core did not compute.
    """
    import control

    pc = _params(p)
    model = _check_model(model)
    u = _check_speed(u)
    dt = _check_dt(dt)
    name = _check_name(name)
    zero = np.zeros(4)
    A, _ = _core.linearize(pc, u, zero, np.zeros(3), model)  # also checks u against its bound
    h_max = _core.rk4_max_step(A) if dt is not None else math.inf
    if dt is not None and dt > h_max:
        pole = _limiting_pole(A)
        raise StepTooLongError(f"dt = {dt:.12g} s is too long for RK4 on the {model} model at rest: its fastest "
                               f"pole {_pole_text(pole)} rad/s needs dt <= {h_max:.12g} s", pole=pole, h_max=h_max)

    def out(t: float, x: np.ndarray, d: np.ndarray, params: Optional[Dict[str, Any]] = None) -> np.ndarray:
        return np.array(x, dtype=float)

    if dt is None:
        def derivative(t: float, x: np.ndarray, d: np.ndarray, params: Optional[Dict[str, Any]] = None) -> np.ndarray:
            return _core.derivatives(pc, u, np.asarray(x, dtype=float), np.asarray(d, dtype=float), model)

        return control.nlsys(derivative, out, inputs=list(INPUT_NAMES), outputs=list(STATE_NAMES),
                             states=list(STATE_NAMES), name=name if name is not None else "trailer_plant")

    return control.nlsys(_rk4_update(pc, u, model, dt), out, inputs=list(INPUT_NAMES), outputs=list(STATE_NAMES), states=list(STATE_NAMES),
                         dt=dt, name=name if name is not None else "trailer_plant")


def _pole_text(pole: complex) -> str:
    return f"{pole.real:.12g}{'' if pole.imag < 0 else '+'}{pole.imag:.12g}j"


def _rk4_update(pc: Any, u: float, model: str, dt: float) -> Callable[..., np.ndarray]:
    """The discrete system's update: one RK4 step of the core over dt with the input held; a step the
    core refuses raises (StepTooLongError with its pole and h_max, else HitchdynError naming the status)."""
    grid = np.array([0.0, dt])
    pose0 = np.zeros(3)

    def step(t: float, x: np.ndarray, d: np.ndarray, params: Optional[Dict[str, Any]] = None) -> np.ndarray:
        dd = np.asarray(d, dtype=float)
        r = _core.simulate(pc, u, np.asarray(x, dtype=float), grid, np.stack((dd, dd)), model, MAX_HITCH_ANGLE,
                           pose0, False)
        if r["rows"] == 0 and r["status"] == _core.Status.StepTooLong:
            pole = complex(r["pole"])
            raise StepTooLongError(f"dt = {dt:.12g} s is too long for RK4 at the state x = {list(map(float, x))} "
                                   f"(t = {t:.12g} s): its fastest pole {_pole_text(pole)} rad/s needs dt <= "
                                   f"{float(r['h_max']):.12g} s", pole=pole, h_max=float(r["h_max"]))
        if r["status"] != _core.Status.Ok or r["rows"] != 2 or r["crossing_row"]:
            st = r["status"]
            raise HitchdynError(f"the RK4 step from t = {t:.12g} s was refused by the core: "
                                f"{_core.status_message(st)} ({st.name})")
        return r["x"][1]

    return step


def _key(z: np.ndarray) -> Tuple[float, ...]:
    return tuple(float(v) for v in np.asarray(z, dtype=float).reshape(-1))


class _ControllerStates:
    """Independent copies of one controller, looked up by their state ``[v_d, r_d, delta_r_last]``.

    python-control calls a discrete system's update and output functions with a state vector; the
    core's controller holds its state inside. Each call takes the copy in that state, copies it again
    and ticks the copy, so no call changes another's controller (nor the caller's), and the state the
    tick reaches is kept for the next sample. The states kept are the origin (the reset controller)
    and the last ``_CACHE`` reached.
    """

    def __init__(self, core: "_core.ControllerCore") -> None:
        self._origin = core
        self._origin_key = _key(self.state(core))
        self._seen: "OrderedDict[Tuple[float, ...], _core.ControllerCore]" = OrderedDict()

    @staticmethod
    def state(core: "_core.ControllerCore") -> np.ndarray:
        xr = core.reference_state
        return np.array([xr[0], xr[1], core.last_command])

    def _add(self, core: "_core.ControllerCore") -> None:
        k = _key(self.state(core))
        self._seen[k] = core
        self._seen.move_to_end(k)
        while len(self._seen) > _CACHE:
            self._seen.popitem(last=False)

    def tick(self, z: np.ndarray, w: np.ndarray) -> Tuple[float, np.ndarray]:
        k = _key(z)
        if len(k) != 3:
            raise ValueError(f"the controller's state must have 3 values, got {len(k)}")
        core = self._seen.get(k)
        if core is None and k == self._origin_key:
            core = self._origin
        if core is None:
            raise ParameterError(f"x = {list(k)}: the controller system starts from its initial state "
                                 f"{list(self._origin_key)} (x0 = 0 after a reset) and then takes only the states "
                                 "its own updates reach; the core's controller cannot be set to another state",
                                 field="x", value=list(k), bound="the initial state or a state the system reached")
        c = copy.copy(core)
        ww = np.asarray(w, dtype=float).reshape(-1)
        dr, _ = c.tick(ww[:4], float(ww[4]), float(ww[5]))
        self._add(c)
        return float(dr), self.state(c)


def controller_iosystem(controller: "Controller", *, reset: bool = True,
                        name: Optional[str] = None) -> "control.NonlinearIOSystem":
    """The real-time controller as a discrete python-control ``NonlinearIOSystem`` (see
    :meth:`hitchdyn.Controller.to_iosystem`)."""
    import control

    from .control.controller import Controller
    from ._model import _flag

    if not isinstance(controller, Controller):
        raise TypeError(f"controller must be a hitchdyn.Controller, got {type(controller).__name__}")
    name = _check_name(name)
    core = copy.copy(controller._c)  # the caller's controller is never ticked
    if _flag(reset, "reset"):
        core.reset()
    states = _ControllerStates(core)

    def update(t: float, z: np.ndarray, w: np.ndarray, params: Optional[Dict[str, Any]] = None) -> np.ndarray:
        return states.tick(z, w)[1]

    def output(t: float, z: np.ndarray, w: np.ndarray, params: Optional[Dict[str, Any]] = None) -> np.ndarray:
        return np.array([states.tick(z, w)[0]])

    sys = control.nlsys(update, output, inputs=list(CONTROLLER_INPUT_NAMES), outputs=["delta_r"],
                        states=list(CONTROLLER_STATE_NAMES), dt=controller.Ts,
                        name=name if name is not None else "rear_steer_controller")
    return sys
