"""The car-trailer models, their Jacobians, equilibria and RK4 simulation (thin layer over C++).

States ``x = [v, r, phi, theta]``: lateral velocity of the vehicle CG [m/s] (+ left), vehicle yaw
rate [rad/s] (+ CCW), hitch-angle rate [rad/s] and hitch angle [rad] (trailer axis from the
vehicle axis, + CCW). Steer ``delta = [delta_f, delta_r, delta_t]`` [rad], + CCW (steer left).
The forward speed ``u`` [m/s] is a parameter, > 0 (at least ``MIN_SPEED``).

Models: ``"linear"`` is eq. (3) of SAE 2003-01-1321; ``"nonlinear"`` is the paper's (A1),
nonlinear in the hitch angle; ``"exact"`` is the fully nonlinear planar rigid-body model (exact
kinematics, centripetal terms and slip angles), which measures the paper's approximations.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Optional, Sequence, Tuple, overload

import numpy as np

from . import _core
from ._errors import ParameterError, StepTooLongError
from ._params import Params, _check_speed, _real

STATE_NAMES = ("v", "r", "phi", "theta")
STATE_UNITS = ("m/s", "rad/s", "rad/s", "rad")
INPUT_NAMES = ("delta_f", "delta_r", "delta_t")
INPUT_UNITS = ("rad", "rad", "rad")
FORCE_NAMES = ("alpha_f", "alpha_r", "alpha_t", "Fyf", "Fyr", "Fyt", "Fxh", "Fyh", "ay")
FORCE_UNITS = ("rad", "rad", "rad", "N", "N", "N", "N", "N", "m/s^2")
POSE_NAMES = ("X", "Y", "psi")
POSE_UNITS = ("m", "m", "rad")
#: Columns of SimResult.to_pandas for the trailer CG's ground pose (the vehicle's are POSE_NAMES).
TRAILER_POSE_NAMES = ("X_trailer", "Y_trailer", "psi_trailer")
MODELS = ("linear", "nonlinear", "exact")

MIN_SPEED: float = _core.MIN_SPEED  #: lowest forward speed accepted [m/s]
MAX_HITCH_ANGLE: float = _core.MAX_HITCH_ANGLE  #: largest |theta| accepted [rad] (89.9 deg)

#: Largest memory one call may take for its arrays [bytes]: 2 GiB. A simulation of too many samples or a
#: sweep or grid of too many points is refused before anything is allocated, with a ParameterError
#: naming the argument and giving the bytes the call would need; split such a call into smaller ones.
MEMORY_BUDGET: int = 2 << 30

# bytes per sample of simulate: t and its copy in the result, x (4), pose (3), trailer pose (3), the
# steer (3) held by the core, and the forces (9) when asked for; of simulate_closed_loop: t and its
# copy, x (4), x_ref (2), delta_r, delta_r applied, delta_f (doubles) and the tick status (int32)
_SIM_SAMPLE_BYTES = 8 * (2 + 4 + 3 + 3 + 3)
_SIM_FORCE_BYTES = 8 * 9
_CLOSED_LOOP_SAMPLE_BYTES = 8 * (2 + 4 + 2 + 1 + 1 + 1) + 4


def _check_memory(nbytes: int, field: str, count: int, what: str) -> None:
    """Refuse a call whose arrays would take more than MEMORY_BUDGET: ParameterError naming ``field``
    (the argument that sets the size: ``count`` ``what``) with the bytes it would need."""
    if nbytes > MEMORY_BUDGET:
        raise ParameterError(f"{field}: {count} {what} would need {nbytes} bytes ({nbytes / 2**30:.2f} GiB), more "
                             f"than the memory budget of one call, hitchdyn.MEMORY_BUDGET = {MEMORY_BUDGET} bytes; "
                             f"split it into smaller calls", field=field, value=count,
                             bound=f"<= {MEMORY_BUDGET} bytes (MEMORY_BUDGET)")


def _params(p: Params) -> "_core.ParamsData":
    if not isinstance(p, Params):
        raise TypeError(f"p must be a hitchdyn.Params, got {type(p).__name__}")
    return p._c


def _float_array(obj, name: str) -> np.ndarray:
    """``obj`` as a float64 array, or TypeError naming ``name`` when it is not an array of real numbers
    (strings, complex values, ragged nesting, objects that are not numbers). Shape and values are
    checked by the caller. Booleans count as 0 and 1, as numpy converts them."""
    try:
        a = np.asarray(obj)
    except (TypeError, ValueError, OverflowError):
        raise TypeError(f"{name} must be an array of real numbers, got {type(obj).__name__}") from None
    if a.dtype.kind in "biuf":
        return a.astype(float, copy=False)
    if a.dtype.kind == "O":
        try:
            return a.astype(float)
        except (TypeError, ValueError, OverflowError):
            pass
    raise TypeError(f"{name} must be an array of real numbers, got {type(obj).__name__} of dtype {a.dtype}")


def _flag(value, name: str) -> bool:
    """A yes/no option: anything with a truth value; TypeError naming ``name`` otherwise (e.g. an array)."""
    try:
        return bool(value)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be True or False, got {type(value).__name__}") from None


def _model(model: str) -> str:
    if not isinstance(model, str) or model not in MODELS:
        raise ValueError(f"model = {model!r} is invalid: must be one of {', '.join(map(repr, MODELS))}")
    return model


def linear_model(p: Params, u: float) -> Tuple[np.ndarray, np.ndarray]:
    """State and input matrices of the linear model, eq. (3) with (A2)/(A3).

    Parameters
    ----------
    p : Params
    u : float
        Forward speed [m/s].

    Returns
    -------
    A : ndarray, shape (4, 4)
        ``x_dot = A x + B delta`` with ``x = [v, r, phi, theta]``.
    B : ndarray, shape (4, 3)
        Input matrix for ``delta = [delta_f, delta_r, delta_t]`` [rad].
    """
    return _core.linear_model(_params(p), _check_speed(u))


def bicycle_model(p: Params, u: float) -> Tuple[np.ndarray, np.ndarray]:
    """The 2-DOF vehicle-only (bicycle) model of eq. (4): states ``[v, r]``, inputs ``[delta_f, delta_r]``."""
    return _core.bicycle_model(_params(p), _check_speed(u))


def derivatives(p: Params, u: float, x, delta, model: str = "nonlinear") -> np.ndarray:
    """State derivative ``x_dot`` (shape (4,)) of the chosen model at state ``x`` and steer ``delta``.

    ``x`` has shape (4,), ``delta`` shape (3,) [rad]; ``|theta| < 89.9 deg``, ``|delta_i| < pi/2``.
    """
    # the fast paths of _params, _check_speed and _model inline (a call costs 0.1 us here); the same checks
    return _core.derivatives(p._c if type(p) is Params else _params(p), u if type(u) is float else _check_speed(u), x,
                     delta, model if type(model) is str and model in MODELS else _model(model))


def linearize(p: Params, u: float, x, delta, model: str = "nonlinear") -> Tuple[np.ndarray, np.ndarray]:
    """Jacobians of :func:`derivatives` at ``(x, delta)``: ``(A, B)``, shapes (4, 4) and (4, 3).

    Analytic for the paper's model (docs/model.md#5-the-nonlinear-model-a1, with the ``dM/dtheta`` term away from
    rest), exact forward-mode derivatives for ``"exact"``, the constant ``(A, B)`` for ``"linear"``.
    """
    return _core.linearize(p._c if type(p) is Params else _params(p), u if type(u) is float else _check_speed(u), x,
                     delta, model if type(model) is str and model in MODELS else _model(model))


def forces(p: Params, u: float, x, delta, model: str = "nonlinear") -> dict:
    """Slip angles [rad], axle lateral forces and hitch force [N] and lateral acceleration [m/s^2].

    Keys ``alpha_f, alpha_r, alpha_t, Fyf, Fyr, Fyt`` (each force in its wheel's frame),
    ``Fxh, Fyh`` (the hitch force on the vehicle, vehicle axes) and ``ay = v_dot + u r``.
    """
    return _core.forces(p._c if type(p) is Params else _params(p), u if type(u) is float else _check_speed(u), x,
                     delta, model if type(model) is str and model in MODELS else _model(model))


def equilibrium(p: Params, u: float, delta, model: str = "nonlinear") -> np.ndarray:
    """Steady state ``[v, r, 0, theta]`` for constant steer ``delta`` on the physical branch.

    The branch of steady states is followed from ``x = 0`` at zero steer by pseudo-arclength
    continuation in the steer amplitude, so a spurious root (hitch angles of 50-80 deg exist)
    is never returned.

    Raises
    ------
    NoEquilibriumError
        When the branch folds before the requested steer (no steady state: lateral
        acceleration beyond what the model can hold): ``s_fold`` is the fraction of the steer at
        the fold, and the message gives that steer. Also when the branch passes the hitch-angle
        limit first (``s_fold`` is NaN then).
    """
    return _core.equilibrium(_params(p), _check_speed(u), delta, _model(model))


@dataclass(frozen=True)
class SimResult:
    """Result of :func:`simulate`.

    Attributes
    ----------
    t : ndarray (N,)
        Sample times [s], a copy of the grid's first N (only the valid rows when the run stopped
        early; never a view of the caller's array). If ``crossing_row``, the last row is the
        hitch-angle crossing inside a step, at ``t[-1] = t_stop``.
    x : ndarray (N, 4)
        States ``[v, r, phi, theta]`` (units in ``state_units``).
    status : hitchdyn.Status
        ``Status.Ok``, or why it stopped early (``HitchAngleLimit`` once ``|theta|`` passed
        ``theta_limit``, ``StepTooLong`` once the step left RK4's stability region for the model
        at the current state, ``NonFinite``...); ``t_stop`` says when.
    pose : ndarray (N, 3)
        Vehicle CG ground position ``X, Y`` [m] and heading ``psi`` [rad].
    trailer_pose : ndarray (N, 3)
        Trailer CG ground position [m] and heading ``psi + theta`` [rad].
    forces : ndarray (N, 9) or None
        Columns ``force_names``: slip angles [rad], axle and hitch forces [N], ``ay`` [m/s^2].
    """

    t: np.ndarray
    x: np.ndarray
    status: "_core.Status"
    t_stop: float
    pose: np.ndarray
    trailer_pose: np.ndarray
    forces: Optional[np.ndarray]
    model: str
    u: float
    state_names: Tuple[str, ...] = STATE_NAMES
    state_units: Tuple[str, ...] = STATE_UNITS
    force_names: Tuple[str, ...] = FORCE_NAMES
    force_units: Tuple[str, ...] = FORCE_UNITS
    #: The last row is the state where ``|theta|`` reached ``theta_limit`` inside a step (an RK4
    #: stage passed the model's own limit, so the step could not be completed), at ``t_stop``.
    #: The state is reached by RK4 sub-steps inside that step. False after ``HitchAngleLimit`` when
    #: even sub-steps do not reach ``theta_limit`` (no state at the crossing exists to report): the
    #: run then ends at the sample before.
    crossing_row: bool = False

    @property
    def ok(self) -> bool:
        """True when the whole grid was simulated."""
        return self.status == _core.Status.Ok

    @property
    def stopped_early(self) -> bool:
        return not self.ok

    def state(self, name: str) -> np.ndarray:
        """One state's time history by name (``"v"``, ``"r"``, ``"phi"``, ``"theta"``)."""
        return self.x[:, _name_index(STATE_NAMES, name)]

    def force(self, name: str) -> np.ndarray:
        """One column of ``forces`` by name (``force_names``)."""
        if self.forces is None:
            raise ValueError("forces were not computed (simulate(..., forces=False))")
        return self.forces[:, _name_index(FORCE_NAMES, name)]

    def plot(self, ax=None, *, states: Sequence[str] = STATE_NAMES):
        """The state histories against time, one axes per state, in SI units (matplotlib, the
        ``plot`` extra).

        Parameters
        ----------
        ax : sequence of matplotlib Axes, optional
            One per state of ``states`` (a new figure with a column of axes when None).
        states : sequence of str, keyword-only
            Which states, by name (``state_names``), in order.

        Returns
        -------
        hitchdyn.plotting.ResultPlot
            ``.figure``, ``.axes`` (one per state) and ``.lines``, as python-control's ``ControlPlot``.
        """
        from .plotting import ResultPlot

        if isinstance(states, str) or not isinstance(states, Sequence) or len(states) == 0 or \
                not all(isinstance(s, str) and s in STATE_NAMES for s in states):
            raise ParameterError(f"states = {states!r:.80} is invalid: must be a non-empty sequence of state names "
                                 f"({', '.join(STATE_NAMES)})", field="states", value=states,
                                 bound=f"names among {', '.join(STATE_NAMES)}")
        cols = [STATE_NAMES.index(s) for s in states]
        import matplotlib.pyplot as plt
        from matplotlib.axes import Axes

        if ax is None:
            fig, axs = plt.subplots(len(cols), 1, sharex=True, squeeze=False, figsize=(6.4, 1.6 + 1.3 * len(cols)),
                                    layout="constrained")
            axes = axs[:, 0]
        else:
            axes = np.empty(1, dtype=object)
            if isinstance(ax, Axes):
                axes[0] = ax
            elif isinstance(ax, (list, tuple, np.ndarray)):
                axes = np.array(list(np.asarray(ax, dtype=object).reshape(-1)) + [None], dtype=object)[:-1]
            if not axes.size or not all(isinstance(a, Axes) for a in axes):
                raise TypeError(f"ax must be a sequence of matplotlib Axes, one per state, got {type(ax).__name__}")
            if axes.size != len(cols):
                raise ParameterError(f"ax holds {axes.size} axes, must hold one per state: {len(cols)}", field="ax",
                                     value=axes.size, bound=f"{len(cols)} axes")
            fig = axes[0].figure
        lines = []
        for a, j in zip(axes, cols):
            lines.append(a.plot(self.t, self.x[:, j], "-", lw=1.4, label=STATE_NAMES[j])[0])
            a.set_ylabel(f"{STATE_NAMES[j]} [{STATE_UNITS[j]}]")
            a.grid(True, alpha=0.3)
        axes[-1].set_xlabel("time [s]")
        axes[0].set_title(f"{self.model} model at {self.u * 3.6:.0f} km/h"
                          + ("" if self.ok else f" (stopped: {self.status.name} at {self.t_stop:.3g} s)"), fontsize=9)
        return ResultPlot(figure=fig, axes=axes, lines=lines)

    def to_pandas(self):
        """The run as a ``pandas.DataFrame`` (pandas is optional: the ``pandas`` extra).

        Columns ``t`` [s], the states, the vehicle pose ``X, Y, psi``, the trailer pose
        ``X_trailer, Y_trailer, psi_trailer`` and, when computed, the forces (``force_names``); SI
        units, listed by column in ``DataFrame.attrs["units"]``. ``attrs`` also holds ``model``,
        ``u`` [m/s] and ``status`` (the status name).
        """
        try:
            import pandas as pd
        except ImportError:
            raise ImportError("SimResult.to_pandas needs pandas, which hitchdyn does not require: install it, "
                              "e.g. with the extra pip install 'hitchdyn[pandas]'") from None
        cols = {"t": self.t}
        units = {"t": "s"}
        groups = [(STATE_NAMES, STATE_UNITS, self.x), (POSE_NAMES, POSE_UNITS, self.pose),
                  (TRAILER_POSE_NAMES, POSE_UNITS, self.trailer_pose)]
        if self.forces is not None:
            groups.append((FORCE_NAMES, FORCE_UNITS, self.forces))
        for names, unit_names, data in groups:
            for j, (n, un) in enumerate(zip(names, unit_names)):
                cols[n] = np.array(data[:, j])
                units[n] = un
        df = pd.DataFrame(cols)
        df.attrs.update(units=units, model=self.model, u=self.u, status=self.status.name)
        return df


def _name_index(names: Tuple[str, ...], name) -> int:
    if not isinstance(name, str) or name not in names:
        raise ValueError(f"name = {name!r} is invalid: must be one of {', '.join(names)}")
    return names.index(name)


def rk4_max_step(A) -> float:
    """Longest RK4 step [s] that keeps every decaying mode of ``A`` decaying.

    For each eigenvalue ``lam`` with ``Re(lam) < 0``, the largest ``h`` with ``|R(h lam)| <= 1``,
    ``R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24`` (RK4's stability function), by bisection along the
    ray. ``inf`` when no mode decays. :func:`simulate` refuses a grid whose longest step exceeds
    this bound for the model linearized at the initial state.
    """
    return _core.rk4_max_step(A)


def _raise_step_too_long(dt: float, pole: complex, h_max: float):
    """The refusal before the first step: a StepTooLongError carrying the pole and the bound."""
    pole = complex(pole)
    raise StepTooLongError(f"t has a step of {dt:.12g} s, too long for RK4 on this model: its fastest pole "
                           f"{pole.real:.12g}{'' if pole.imag < 0 else '+'}{pole.imag:.12g}j rad/s needs dt <= "
                           f"{h_max:.12g} s", pole=pole, h_max=float(h_max))


def simulate(p: Params, u: float, x0, t, delta, model: str = "nonlinear", *,
             theta_limit: float = MAX_HITCH_ANGLE, pose0=(0.0, 0.0, 0.0), forces: bool = True) -> SimResult:
    """Fixed-step RK4 simulation on the time grid ``t``, run entirely in C++ (GIL released).

    Parameters
    ----------
    p : Params
    u : float
        Forward speed [m/s].
    x0 : array_like (4,)
        Initial state ``[v, r, phi, theta]``.
    t : array_like (N,)
        Strictly increasing sample times [s]; each interval is one RK4 step.
    delta : array_like (N, 3) or (3,)
        Steer ``[delta_f, delta_r, delta_t]`` [rad] at each sample, held over the following step
        (zero-order hold); a (3,) vector is held over the whole run.
    model : {"nonlinear", "linear", "exact"}
    theta_limit : float, keyword-only
        Jackknife limit [rad]: the run stops with ``Status.HitchAngleLimit`` once ``|theta|``
        exceeds it (that sample is kept; if the step cannot be completed because an RK4 stage
        passed the model's own limit, the last row is the crossing inside it, at ``t_stop``,
        whenever that state exists; see ``SimResult.crossing_row``).
    pose0 : array_like (3,), keyword-only
        Initial vehicle pose ``[X, Y, psi]`` [m, m, rad].
    forces : bool, keyword-only
        Also return slip angles and forces at each sample.

    Returns
    -------
    SimResult

    Raises
    ------
    StepTooLongError
        The longest step of ``t`` lies outside RK4's stability region for the model linearized at
        the start (``pole``, ``h_max``). Along the run the step is checked against the model at the
        current state (re-linearized when the state has moved enough); a run that leaves the
        region stops with ``Status.StepTooLong`` and the rows so far.
    """
    # the edge's fast paths (a float speed, a float64 grid, a bool flag) skip only conversions; every
    # value is still checked, by the core in its one pass (the steer, x0, pose0, the grid's order)
    u = _check_speed(u)
    if type(model) is not str or model not in MODELS:
        model = _model(model)
    tt = t if type(t) is np.ndarray and t.dtype == _FLOAT64 else _float_array(t, "t")
    if tt.ndim != 1:
        raise ValueError(f"t must have shape (N,), got {tt.shape}")
    if type(forces) is not bool:
        forces = _flag(forces, "forces")
    _check_memory(tt.shape[0] * (_SIM_SAMPLE_BYTES + (_SIM_FORCE_BYTES if forces else 0)), "t", tt.shape[0],
                  "samples of a simulation")
    if type(theta_limit) is not float:
        theta_limit = _real(theta_limit, "theta_limit", "rad")
    # delta of shape (3,) is held over the run by the core itself; other than float64 it is converted
    # here, as before (an object array of numbers, a list of Fractions)
    d = delta if type(delta) is np.ndarray and delta.dtype == _FLOAT64 else _float_array(delta, "delta")
    r = _core.simulate(_params(p), u, x0, tt, d, model, theta_limit, pose0, forces)
    if r["rows"] == 0:
        if r["status"] == _core.Status.StepTooLong:
            _raise_step_too_long(float(np.max(np.diff(tt))), r["pole"], r["h_max"])
        # not even the first row (its forces) could be computed at x0
        raise ValueError(f"simulate at x0: {_core.status_message(r['status'])} ({r['status'].name})")
    return _sim_result(t=r["t"], x=r["x"], status=r["status"], t_stop=r["t_stop"], pose=r["pose"],
                       trailer_pose=r["trailer_pose"], forces=r["forces"], model=model, u=u,
                       crossing_row=bool(r["crossing_row"]))


_FLOAT64 = np.dtype(np.float64)


def _sim_result(**fields) -> SimResult:
    """A SimResult from the core's arrays, without the frozen dataclass's __init__ (one
    object.__setattr__ per field, most of a short run's cost at the edge): the same object, the
    class's defaults for the fields not given."""
    r = object.__new__(SimResult)
    r.__dict__.update(fields)
    return r


@overload
def kph(speed_kph: float) -> float: ...
@overload
def kph(speed_kph: Any) -> Any: ...


def kph(speed_kph: Any) -> Any:
    """km/h to m/s (an edge helper: everything inside is SI); scalars give a float, arrays an array.

    A plain unit conversion, element by element: it checks only that the input is made of real
    numbers (TypeError naming ``speed_kph`` otherwise); nan and inf convert to themselves, and the
    functions that take the speed check its value.
    """
    a = _float_array(speed_kph, "speed_kph")
    return a / 3.6 if a.ndim else float(a) / 3.6


@overload
def deg(angle_deg: float) -> float: ...
@overload
def deg(angle_deg: Any) -> Any: ...


def deg(angle_deg: Any) -> Any:
    """Degrees to radians (an edge helper; a unit conversion like :func:`kph`, checking only that
    the input is made of real numbers)."""
    a = _float_array(angle_deg, "angle_deg")
    return np.deg2rad(a) if a.ndim else math.radians(float(a))
