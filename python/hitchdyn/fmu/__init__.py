"""FMI 2.0 FMUs of the plant (:func:`export`) and of the controller with its estimator
(:func:`export_controller`), Model Exchange and Co-Simulation in one file each.

:func:`export` writes an ``.fmu`` (a zip): ``modelDescription.xml``, the FMU binary built with this
package (``binaries/<platform>/hitchdyn_fmu.so``: the fmi2* functions over hitchdyn's C interface)
and ``resources/hitchdyn_start.txt``, the start values the binary starts from (the same values as the
model description's). The variables:

* parameters: the 12 fields of :class:`hitchdyn.Params` (SI units), the forward speed ``u`` [m/s]
  and the integer ``model`` (0 linear, 1 nonlinear, 2 exact), fixed after initialization;
* inputs: ``delta_f``, ``delta_r``, ``delta_t`` [rad];
* outputs: the states ``v`` [m/s], ``r`` [rad/s], ``phi`` [rad/s], ``theta`` [rad] (continuous states
  for Model Exchange, their start values the initial state), ``a_y = v_dot + u r`` [m/s^2] (lateral
  acceleration of the vehicle CG) and ``r2 = r + phi`` [rad/s] (trailer yaw rate).

Co-Simulation advances one RK4 step of the core per communication step, the inputs held over it, and
refuses (``fmi2Error``, with a log message) a step outside RK4's stability region for the model
linearized at the current point, as :func:`hitchdyn.simulate` does. A parameter set the model refuses
fails ``fmi2ExitInitializationMode`` with ``fmi2Error`` and a log message naming the field, its value
and its bound. See docs/embedding.md for the platforms covered.

:func:`export_controller` writes the controller FMU: the gain schedule, the parameter set, ``Ts`` and
the command limits as parameters, the measurements (the estimator's channels with their valid
flags), the measured steers and speed as inputs, the command ``delta_r``, the reference state and
the estimate as outputs, and the estimator's design points in ``resources/hitchdyn_controller.txt``
(binary ``hitchdyn_controller_fmu``). Every status of the C interface other than ``HD_OK`` is an
``fmi2Error`` with a log message naming it, except its four warnings (a usable output), which are
``fmi2Warning``.
"""

from __future__ import annotations

import io
import math
import os
import sys
import uuid
import warnings
import zipfile
from pathlib import Path
from typing import Optional, Sequence, Tuple
from xml.etree import ElementTree as ET

import numpy as np

from .._errors import ParameterError
from .._model import INPUT_NAMES, MAX_HITCH_ANGLE, MODELS, STATE_NAMES, _model, linearize, rk4_max_step
from .._params import FIELDS, Params, _check_speed, nominal

__all__ = ["CONTROLLER_CHANNELS", "CONTROLLER_MODEL_IDENTIFIER", "MODEL_IDENTIFIER", "PLATFORM", "binary_path", "export",
           "export_controller"]

#: The FMU's model identifier: its binary is ``binaries/<platform>/hitchdyn_fmu.<so|dylib|dll>``.
MODEL_IDENTIFIER = "hitchdyn_fmu"

# The binary's table of value references (cpp/src/fmu/hitchdyn_fmu.cpp): reals 0-11 the fields,
# 12 u, 13-15 the inputs, 16-19 the states, 20 a_y, 21 r2, 22-25 the states' derivatives; integer 0
# the model.
_VR_U, _VR_INPUT, _VR_STATE, _VR_AY, _VR_R2, _VR_DER = 12, 13, 16, 20, 21, 22

# FMI unit names of the fields' units (hitchdyn.FIELDS) and the SI base-unit exponents of each unit used
_FIELD_UNIT = {"kg": "kg", "kg m^2": "kg.m2", "m": "m", "N/rad": "N/rad"}
_UNITS = {
    "kg": {"kg": 1}, "kg.m2": {"kg": 1, "m": 2}, "m": {"m": 1}, "N/rad": {"kg": 1, "m": 1, "s": -2, "rad": -1},
    "m/s": {"m": 1, "s": -1}, "m/s2": {"m": 1, "s": -2}, "rad": {"rad": 1}, "rad/s": {"rad": 1, "s": -1},
    "rad/s2": {"rad": 1, "s": -2},
}
_STATE_UNIT = ("m/s", "rad/s", "rad/s", "rad")
_DER_UNIT = ("m/s2", "rad/s2", "rad/s2", "rad/s")
_STATE_TEXT = ("lateral velocity of the vehicle CG", "vehicle yaw rate", "hitch-angle rate d(theta)/dt",
               "hitch angle (trailer axis from vehicle axis)")
_INPUT_TEXT = ("front road-wheel steer", "rear road-wheel steer", "trailer-axle steer, from the trailer axis")


def _platform() -> str:
    bits = "64" if sys.maxsize > 2**32 else "32"
    if sys.platform.startswith("win"):
        return "win" + bits
    if sys.platform == "darwin":
        return "darwin" + bits
    return "linux" + bits


#: The FMI platform folder of this installation (``linux64`` for the wheels built here).
PLATFORM = _platform()
_SUFFIX = {"win": ".dll", "darwin": ".dylib"}.get(PLATFORM[:-2], ".so")


def binary_path() -> Path:
    """Path of the FMU binary installed with the package (FileNotFoundError if this build has none)."""
    p = Path(__file__).resolve().parent / "binaries" / PLATFORM / (MODEL_IDENTIFIER + _SUFFIX)
    if not p.is_file():
        raise FileNotFoundError(f"this installation of hitchdyn has no FMU binary for {PLATFORM} ({p.name}); the "
                                "wheel builds it with the extension (CMake option HITCHDYN_BUILD_FMU)")
    return p


def _num(v: float) -> str:
    return repr(float(v))  # shortest text that reads back to the same double


def _initial_state(x0) -> Tuple[float, ...]:
    if x0 is None:
        return (0.0, 0.0, 0.0, 0.0)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # complex parts dropped, overflow: refused, not converted
            x = np.asarray(x0, dtype=float)
    except (TypeError, ValueError, OverflowError, Warning):
        raise ParameterError(f"x0 = {x0!r:.80} is invalid: must be 4 finite numbers [v, r, phi, theta]", field="x0",
                             value=x0, bound="4 finite numbers") from None
    if x.shape != (4,) or not np.all(np.isfinite(x)) or not abs(x[3]) < MAX_HITCH_ANGLE:
        raise ParameterError(f"x0 = {x0!r:.80} is invalid: must be 4 finite numbers [v, r, phi, theta] with |theta| < "
                             f"{MAX_HITCH_ANGLE!r} rad", field="x0", value=x0,
                             bound=f"4 finite numbers, |theta| < {MAX_HITCH_ANGLE!r} rad")
    return tuple(float(v) for v in x)


def _step_size(p: Params, u: float, model: str) -> float:
    """The default experiment's step: 1 ms (the rate of the project's control loop), or half the RK4
    bound at straight running where that is shorter."""
    A, _ = linearize(p, u, np.zeros(4), np.zeros(3), model)
    h = float(rk4_max_step(A))
    return 1e-3 if not math.isfinite(h) or 0.5 * h >= 1e-3 else 0.5 * h


def _scalar(parent, name, vr, causality, variability, description, kind="Real", unit=None, start=None,
            initial=None, derivative=None) -> None:
    """One ScalarVariable element of the model description, with its type element (kind)."""
    attrs = {"name": name, "valueReference": str(vr), "causality": causality, "variability": variability,
             "description": description}
    if initial is not None:
        attrs["initial"] = initial
    sv = ET.SubElement(parent, "ScalarVariable", attrs)
    el = {}
    if unit is not None:
        el["unit"] = unit
    if start is not None:
        el["start"] = start if isinstance(start, str) else _num(start)
    if derivative is not None:
        el["derivative"] = str(derivative)
    ET.SubElement(sv, kind, el)


def _real(parent, name, vr, causality, variability, description, unit=None, start=None, initial=None,
          derivative=None) -> None:
    _scalar(parent, name, vr, causality, variability, description, "Real", unit, start, initial, derivative)


def _model_description(p: Params, u: float, model: str, x0: Sequence[float], guid: str) -> bytes:
    from .. import __version__

    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "2.0", "modelName": f"hitchdyn_{model}", "guid": guid,
        "description": f"hitchdyn {model} car-trailer model (SAE 2003-01-1321), the plant of the C interface",
        "generationTool": f"hitchdyn {__version__}", "variableNamingConvention": "flat",
        "numberOfEventIndicators": "0"})
    common = {"modelIdentifier": MODEL_IDENTIFIER, "canNotUseMemoryManagementFunctions": "false",
              "canGetAndSetFMUstate": "false", "canSerializeFMUstate": "false",
              "providesDirectionalDerivative": "false"}
    ET.SubElement(root, "ModelExchange", dict(common, completedIntegratorStepNotNeeded="true"))
    ET.SubElement(root, "CoSimulation", dict(common, canHandleVariableCommunicationStepSize="true",
                                             canInterpolateInputs="false", maxOutputDerivativeOrder="0",
                                             canRunAsynchronuously="false"))
    units = ET.SubElement(root, "UnitDefinitions")
    for name, exps in _UNITS.items():
        un = ET.SubElement(units, "Unit", {"name": name})
        ET.SubElement(un, "BaseUnit", {k: str(v) for k, v in exps.items()})
    cats = ET.SubElement(root, "LogCategories")
    ET.SubElement(cats, "Category", {"name": "logStatusError", "description": "refusals: always reported"})
    ET.SubElement(cats, "Category", {"name": "logAll", "description": "everything else, with debug logging on"})
    ET.SubElement(root, "DefaultExperiment", {"startTime": "0.0", "stepSize": _num(_step_size(p, u, model))})

    mv = ET.SubElement(root, "ModelVariables")
    for vr, (name, (unit, text)) in enumerate(FIELDS.items()):
        _real(mv, name, vr, "parameter", "fixed", text, _FIELD_UNIT[unit], getattr(p, name), "exact")
    _real(mv, "u", _VR_U, "parameter", "fixed", "forward speed", "m/s", u, "exact")
    for k, name in enumerate(INPUT_NAMES):
        _real(mv, name, _VR_INPUT + k, "input", "continuous", _INPUT_TEXT[k], "rad", 0.0)
    for k, name in enumerate(STATE_NAMES):
        _real(mv, name, _VR_STATE + k, "output", "continuous", _STATE_TEXT[k], _STATE_UNIT[k], x0[k], "exact")
    _real(mv, "a_y", _VR_AY, "output", "continuous", "lateral acceleration of the vehicle CG, v_dot + u r", "m/s2",
          initial="calculated")
    _real(mv, "r2", _VR_R2, "output", "continuous", "trailer yaw rate, r + phi", "rad/s", initial="calculated")
    first_state = len(FIELDS) + 1 + len(INPUT_NAMES) + 1  # 1-based index of v
    for k, name in enumerate(STATE_NAMES):
        _real(mv, f"der({name})", _VR_DER + k, "local", "continuous", f"d({name})/dt", _DER_UNIT[k],
              initial="calculated", derivative=first_state + k)
    sv = ET.SubElement(mv, "ScalarVariable", {"name": "model", "valueReference": "0", "causality": "parameter",
                                               "variability": "fixed", "initial": "exact",
                                               "description": "0 linear, 1 nonlinear, 2 exact"})
    ET.SubElement(sv, "Integer", {"start": str(MODELS.index(model)), "min": "0", "max": "2"})

    ms = ET.SubElement(root, "ModelStructure")
    outputs = ET.SubElement(ms, "Outputs")
    for k in range(6):
        ET.SubElement(outputs, "Unknown", {"index": str(first_state + k)})
    ders = ET.SubElement(ms, "Derivatives")
    for k in range(4):
        ET.SubElement(ders, "Unknown", {"index": str(first_state + 6 + k)})
    init = ET.SubElement(ms, "InitialUnknowns")
    for k in range(4, 10):
        ET.SubElement(init, "Unknown", {"index": str(first_state + k)})
    ET.indent(root)
    buf = io.BytesIO()
    ET.ElementTree(root).write(buf, encoding="UTF-8", xml_declaration=True)
    return buf.getvalue()


def export(path: "str | os.PathLike[str]", model: str = "nonlinear", *, params: Optional[Params] = None, u: float,
           x0=None) -> Path:
    """Write an FMI 2.0 FMU (Model Exchange and Co-Simulation) of the plant to ``path``.

    Parameters
    ----------
    path : str or path-like
        The ``.fmu`` file to write (replaced if it exists).
    model : {"nonlinear", "linear", "exact"}
    params : Params, keyword-only
        The parameter set: the FMU parameters' start values (default: :func:`hitchdyn.nominal`).
    u : float, keyword-only
        Forward speed [m/s], the start value of the FMU parameter ``u``.
    x0 : array_like (4,), keyword-only
        Initial state ``[v, r, phi, theta]``, the start values of the outputs ``v, r, phi, theta``
        (default zeros).

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    ParameterError
        ``u`` below ``MIN_SPEED`` or not finite, ``x0`` not 4 finite numbers with ``|theta|`` below
        ``MAX_HITCH_ANGLE``, or a parameter set the chosen model refuses (the error names the field and
        its bound).
    TypeError
        ``params`` not a :class:`Params`.
    FileNotFoundError
        This installation has no FMU binary for its platform.
    """
    model = _model(model)
    if params is None:
        params = nominal()
    if not isinstance(params, Params):
        raise TypeError(f"params must be a hitchdyn.Params, not {type(params).__name__}")
    u = _check_speed(u)
    xs = _initial_state(x0)
    # the model's own setup refuses what the FMU would refuse at initialization (u below MIN_SPEED,
    # sets too extreme for double precision), with the field and its bound
    linearize(params, u, np.zeros(4), np.zeros(3), model)
    binary = binary_path()
    ident = "|".join([model, _num(u)] + [_num(getattr(params, f)) for f in FIELDS] + [_num(v) for v in xs])
    guid = "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, "hitchdyn-fmu:" + ident)) + "}"
    start = ["# start values of the hitchdyn FMU (the model description's), read by its binary at instantiation",
             f"model {MODELS.index(model)}"]
    start += [f"{f} {_num(getattr(params, f))}" for f in FIELDS]
    start += [f"u {_num(u)}"] + [f"{n} {_num(v)}" for n, v in zip(STATE_NAMES, xs)]
    out = Path(path)
    with zipfile.ZipFile(out, "w", compression=zipfile.ZIP_DEFLATED) as z:
        z.writestr("modelDescription.xml", _model_description(params, u, model, xs, guid))
        z.write(binary, f"binaries/{PLATFORM}/{MODEL_IDENTIFIER}{_SUFFIX}")
        z.writestr("resources/hitchdyn_start.txt", "\n".join(start) + "\n")
    return out


# ------------------------------------------------------------------------------ the controller FMU
#: The controller FMU's model identifier: its binary is ``binaries/<platform>/hitchdyn_controller_fmu.<so|...>``.
CONTROLLER_MODEL_IDENTIFIER = "hitchdyn_controller_fmu"

# The binary's table of value references (cpp/src/fmu/hitchdyn_controller_fmu.cpp): reals 0-11 the
# fields, 12 Ts, 13 max_angle, 14 max_rate, 15-18 the measurement channels 0-3, 19 delta_f,
# 20 delta_r_applied, 21 u, 22 delta_r, 23-24 the reference state, 25.. the estimate, 100 + 8 i + k
# the gain point i; booleans 0-3 the channels' valid flags; integers 0-1 the statuses.
_CVR_TS, _CVR_MAX_ANGLE, _CVR_MAX_RATE, _CVR_Y, _CVR_DF, _CVR_DRA, _CVR_U, _CVR_DR, _CVR_REF, _CVR_XHAT, _CVR_GAIN = (
    12, 13, 14, 15, 19, 20, 21, 22, 23, 25, 100)
#: The measurement channels the controller FMU takes as inputs: the channels an estimator can
#: measure (``hitchdyn.estimation.MEASURED_CHANNELS``, the first four of ``SENSOR_NAMES``).
CONTROLLER_CHANNELS: Tuple[str, ...] = ("yaw_rate", "lateral_acc", "hitch_angle", "trailer_yaw_rate")
_CHANNEL_UNIT = ("rad/s", "m/s2", "rad", "rad/s")
_CHANNEL_TEXT = ("measured yaw rate of the vehicle", "measured lateral acceleration (accelerometer)",
                 "measured hitch angle", "measured yaw rate of the trailer")
_ESTIMATE_UNIT = {"v": "m/s", "r": "rad/s", "phi": "rad/s", "theta": "rad", "gyro_bias": "rad/s",
                  "acc_bias": "m/s2", "trailer_gyro_bias": "rad/s", "car_force": "N", "trailer_force": "N"}
_GAIN_FIELDS = (("u", "m/s", "design speed"), ("Kx[0]", None, "state gain on v [rad/(m/s)]"),
                ("Kx[1]", None, "state gain on r [rad/(rad/s)]"), ("Kx[2]", None, "state gain on phi [rad/(rad/s)]"),
                ("Kx[3]", None, "state gain on theta [rad/rad]"), ("Kref[0]", None, "reference gain on v_d [rad/(m/s)]"),
                ("Kref[1]", None, "reference gain on r_d [rad/(rad/s)]"), ("Kff", None, "feedforward from delta_f [rad/rad]"))


def _controller_binary() -> Path:
    p = Path(__file__).resolve().parent / "binaries" / PLATFORM / (CONTROLLER_MODEL_IDENTIFIER + _SUFFIX)
    if not p.is_file():
        raise FileNotFoundError(f"this installation of hitchdyn has no controller FMU binary for {PLATFORM} ({p.name}); "
                                "the wheel builds it with the extension (CMake option HITCHDYN_BUILD_FMU)")
    return p


def _controller_description(p: Params, gains, Ts: float, max_angle: float, max_rate: float, sched, guid: str) -> bytes:
    from .. import __version__

    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "2.0", "modelName": "hitchdyn_controller", "guid": guid,
        "description": "hitchdyn rear-steer controller (SAE 2003-01-1321, eqs. 8-12) on the estimate of its steady-state "
                       "Kalman filter, the real-time pair of the C interface, ticked every Ts (in Model Exchange: a "
                       "time event every Ts)",
        "generationTool": f"hitchdyn {__version__}", "variableNamingConvention": "flat", "numberOfEventIndicators": "0"})
    common = {"modelIdentifier": CONTROLLER_MODEL_IDENTIFIER, "canNotUseMemoryManagementFunctions": "false",
              "canGetAndSetFMUstate": "false", "canSerializeFMUstate": "false", "providesDirectionalDerivative": "false"}
    ET.SubElement(root, "ModelExchange", dict(common, completedIntegratorStepNotNeeded="true"))
    ET.SubElement(root, "CoSimulation", dict(common, canHandleVariableCommunicationStepSize="true",
                                             canInterpolateInputs="false", maxOutputDerivativeOrder="0",
                                             canRunAsynchronuously="false"))
    units = ET.SubElement(root, "UnitDefinitions")
    used = dict(_UNITS, s={"s": 1}, N={"kg": 1, "m": 1, "s": -2})
    for name, exps in used.items():
        un = ET.SubElement(units, "Unit", {"name": name})
        ET.SubElement(un, "BaseUnit", {k: str(v) for k, v in exps.items()})
    cats = ET.SubElement(root, "LogCategories")
    ET.SubElement(cats, "Category", {"name": "logStatusError", "description": "refusals: always reported"})
    ET.SubElement(cats, "Category", {"name": "logStatusWarning",
                                     "description": "a warning status beginning (saturated or fallback command, "
                                                    "rejected measurement): always reported"})
    ET.SubElement(cats, "Category", {"name": "logAll", "description": "everything else, with debug logging on"})
    ET.SubElement(root, "DefaultExperiment", {"startTime": "0.0", "stepSize": _num(Ts)})

    mv = ET.SubElement(root, "ModelVariables")
    index = []  # (name, causality) in order: 1-based index = position + 1
    def add(name, vr, causality, variability, text, kind="Real", unit=None, start=None, initial=None):
        _scalar(mv, name, vr, causality, variability, text, kind, unit, start, initial)
        index.append((name, causality))

    for vr, (name, (unit, text)) in enumerate(FIELDS.items()):
        add(name, vr, "parameter", "fixed", text, unit=_FIELD_UNIT[unit], start=getattr(p, name), initial="exact")
    add("Ts", _CVR_TS, "parameter", "fixed", "sample time (the estimator's design sample time)", unit="s", start=Ts,
        initial="exact")
    add("max_angle", _CVR_MAX_ANGLE, "parameter", "fixed", "rear-steer angle limit", unit="rad", start=max_angle,
        initial="exact")
    add("max_rate", _CVR_MAX_RATE, "parameter", "fixed", "rear-steer rate limit", unit="rad/s", start=max_rate,
        initial="exact")
    for i in range(gains.speeds.size):
        row = (gains.speeds[i], *gains.Kx[i], *gains.Kref[i], gains.Kff[i])
        for k, (field, unit, text) in enumerate(_GAIN_FIELDS):
            add(f"gain[{i}].{field}", _CVR_GAIN + 8 * i + k, "parameter", "fixed", f"gain-schedule point {i}: {text}",
                unit=unit, start=row[k], initial="exact")
    chans = [CONTROLLER_CHANNELS.index(c) for c in sched.measurements]
    for ch in sorted(chans):
        add(CONTROLLER_CHANNELS[ch], _CVR_Y + ch, "input", "continuous", _CHANNEL_TEXT[ch], unit=_CHANNEL_UNIT[ch],
            start=0.0)
    for ch in sorted(chans):
        add(CONTROLLER_CHANNELS[ch] + "_valid", ch, "input", "discrete",
            f"{CONTROLLER_CHANNELS[ch]} holds a new sample (read at the first tick of a step)", kind="Boolean",
            start="false")
    add("delta_f", _CVR_DF, "input", "continuous", "measured front road-wheel steer", unit="rad", start=0.0)
    add("delta_r_applied", _CVR_DRA, "input", "continuous",
        "measured rear road-wheel steer as applied (the estimator's input; delta_r itself for an ideal actuator)",
        unit="rad", start=0.0)
    add("u", _CVR_U, "input", "continuous", "measured forward speed", unit="m/s", start=float(gains.speeds[0]))
    outputs = len(index)
    add("delta_r", _CVR_DR, "output", "discrete", "rear road-wheel steer command of the last tick", unit="rad",
        initial="calculated")
    add("v_ref", _CVR_REF, "output", "discrete", "reference vehicle's lateral velocity v_d", unit="m/s",
        initial="calculated")
    add("r_ref", _CVR_REF + 1, "output", "discrete", "reference vehicle's yaw rate r_d", unit="rad/s",
        initial="calculated")
    for j, s in enumerate(sched.states):
        add(f"{s}_hat", _CVR_XHAT + j, "output", "discrete", f"estimate of {s} after the last tick",
            unit=_ESTIMATE_UNIT.get(s), initial="calculated")
    for k, (name, text) in enumerate((("controller_status", "hd_status of the controller's last tick"),
                                      ("estimator_status", "hd_status of the estimator's last tick"))):
        add(name, k, "output", "discrete", text + " (0 ok; 15-17, 19 warnings)", kind="Integer", initial="calculated")

    ms = ET.SubElement(root, "ModelStructure")
    out_el = ET.SubElement(ms, "Outputs")
    for i in range(outputs, len(index)):
        # no dependencies attribute: at a tick (a Model Exchange time event) the outputs follow the inputs
        ET.SubElement(out_el, "Unknown", {"index": str(i + 1)})
    init = ET.SubElement(ms, "InitialUnknowns")
    for i in range(outputs, len(index)):
        ET.SubElement(init, "Unknown", {"index": str(i + 1)})
    ET.indent(root)
    buf = io.BytesIO()
    ET.ElementTree(root).write(buf, encoding="UTF-8", xml_declaration=True)
    return buf.getvalue()


def _controller_resources(p: Params, gains, Ts: float, max_angle: float, max_rate: float, sched, gate) -> str:
    """resources/hitchdyn_controller.txt: "key count value..." records in the binary's order."""
    from .._core import MAX_ESTIMATOR_MEASUREMENTS as M, MAX_ESTIMATOR_STATES as N
    from ..estimation.design import _pad
    from ..estimation.estimator import _pack

    def rec(key, values) -> str:
        vals = [_num(v) for v in np.asarray(values, dtype=float).reshape(-1)]
        return f"{key} {len(vals)} " + " ".join(vals)

    lines = [rec(f, [getattr(p, f)]) for f in FIELDS]
    lines += [rec("Ts", [Ts]), rec("max_angle", [max_angle]), rec("max_rate", [max_rate]),
              rec("n_gain", [gains.speeds.size]),
              rec("gain", np.column_stack([gains.speeds, gains.Kx, gains.Kref, gains.Kff]))]
    speeds, n, m, Ad, Bd, C, D, K, Si, S_diag = _pack(sched)
    S = 1 << M
    lines += [rec("estimator_Ts", [sched.Ts]), rec("states", [n]), rec("measurements", [m]), rec("points", [speeds.size]),
              rec("channels", [CONTROLLER_CHANNELS.index(c) for c in sched.measurements]), rec("gate", gate)]
    pts = [np.concatenate([[speeds[i]], _pad(Ad[i], (N, N)).ravel(), _pad(Bd[i], (N, 2)).ravel(),
                           _pad(C[i], (M, N)).ravel(), _pad(D[i], (M, 2)).ravel(), _pad(K[i], (S, N, M)).ravel(),
                           _pad(Si[i], (S, M, M)).ravel(), _pad(S_diag[i], (M,)).ravel()]) for i in range(speeds.size)]
    lines.append(rec("point", np.concatenate(pts)))
    return "\n".join(lines) + "\n"


def export_controller(path: "str | os.PathLike[str]", controller, *, estimator, params: Optional[Params] = None,
                      Ts: Optional[float] = None, max_angle: Optional[float] = None,
                      max_rate: Optional[float] = None) -> Path:
    """Write an FMI 2.0 FMU (Co-Simulation and Model Exchange) of the rear-steer controller with its
    estimator to ``path``.

    Every ``Ts`` the FMU updates the estimator (:class:`hitchdyn.estimation.Estimator`) with the
    measurements and ticks the controller (:class:`hitchdyn.Controller`) on the estimate, as the C
    interface's ``hd_estimator_update`` and ``hd_controller_tick`` do: in Co-Simulation a
    communication step of ``k Ts`` runs ``k`` ticks, in Model Exchange each tick is a time event (see
    docs/embedding.md for the variables and the timing).

    Parameters
    ----------
    path : str or path-like
        The ``.fmu`` file to write (replaced if it exists).
    controller : Controller or GainSchedule
        A :class:`hitchdyn.Controller` gives the parameter set, the schedule, ``Ts`` and the command
        limits (then ``params``, ``Ts``, ``max_angle`` and ``max_rate`` are not given); a
        :class:`hitchdyn.GainSchedule` takes them from the keywords.
    estimator : Estimator or EstimatorSchedule, keyword-only
        The filter: an :class:`~hitchdyn.estimation.Estimator` (its gate is kept) or an
        :class:`~hitchdyn.estimation.EstimatorSchedule` (the default gate). Its measurements are the
        FMU's measurement inputs.
    params : Params, keyword-only
        With a schedule: the vehicle (default :func:`hitchdyn.nominal`).
    Ts : float, keyword-only
        With a schedule: the sample time [s] (default: the estimator's). It must be the estimator's.
    max_angle, max_rate : float, keyword-only
        With a schedule: the command limits [rad], [rad/s] (defaults: the actuator's,
        ``ACTUATOR_MAX_ANGLE`` and ``ACTUATOR_MAX_RATE``).

    The schedule's gains, the parameter set, ``Ts`` and the limits are FMU parameters (their start
    values these); the estimator's design points (about a thousand numbers per speed) are in the
    FMU's resources file.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    ParameterError
        A setting the controller or the estimator refuses, or ``Ts`` not the estimator's (field
        ``Ts``).
    TypeError
        ``controller`` not a Controller or a GainSchedule, ``estimator`` not an Estimator or an
        EstimatorSchedule, ``params`` not a :class:`Params`, or a Controller given with the keywords
        it carries.
    FileNotFoundError
        This installation has no controller FMU binary for its platform.
    """
    from .. import _core
    from ..control.controller import Controller
    from ..control.schedule import GainSchedule
    from ..estimation.design import EstimatorSchedule
    from ..estimation.estimator import Estimator

    if isinstance(estimator, Estimator):
        sched, gate = estimator.schedule, estimator.gate
    elif isinstance(estimator, EstimatorSchedule):
        est = Estimator(estimator)  # the core's own checks of the design
        sched, gate = estimator, est.gate
    else:
        raise TypeError(f"estimator must be a hitchdyn.estimation.Estimator or EstimatorSchedule, not "
                        f"{type(estimator).__name__}")
    if isinstance(controller, Controller):
        given = [k for k, v in (("params", params), ("Ts", Ts), ("max_angle", max_angle), ("max_rate", max_rate))
                 if v is not None]
        if given:
            raise TypeError(f"{', '.join(given)}: a Controller carries its own; pass a GainSchedule to set them")
        ctl = controller
    elif isinstance(controller, GainSchedule):
        if params is None:
            params = nominal()
        if not isinstance(params, Params):
            raise TypeError(f"params must be a hitchdyn.Params, not {type(params).__name__}")
        ctl = Controller(params, controller, Ts=sched.Ts if Ts is None else Ts,
                         max_angle=_core.ACTUATOR_MAX_ANGLE if max_angle is None else max_angle,
                         max_rate=_core.ACTUATOR_MAX_RATE if max_rate is None else max_rate)
    else:
        raise TypeError(f"controller must be a hitchdyn.Controller or GainSchedule, not {type(controller).__name__}")
    p, gains = ctl.params, ctl.schedule
    Ts_, angle, rate = float(ctl.Ts), float(ctl._c.max_angle), float(ctl._c.max_rate)
    if not abs(Ts_ - sched.Ts) <= 1e-9 * sched.Ts:
        raise ParameterError(f"Ts = {Ts_!r} s is invalid: it must be the estimator's design sample time {sched.Ts!r} s",
                             field="Ts", value=Ts_, bound=f"{sched.Ts!r} s")
    binary = _controller_binary()
    res = _controller_resources(p, gains, Ts_, angle, rate, sched, gate)
    guid = "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, "hitchdyn-controller-fmu:" + res)) + "}"
    out = Path(path)
    with zipfile.ZipFile(out, "w", compression=zipfile.ZIP_DEFLATED) as z:
        z.writestr("modelDescription.xml", _controller_description(p, gains, Ts_, angle, rate, sched, guid))
        z.write(binary, f"binaries/{PLATFORM}/{CONTROLLER_MODEL_IDENTIFIER}{_SUFFIX}")
        z.writestr("resources/hitchdyn_controller.txt", res)
    return out
