"""Parameter sets of the car-trailer model: validation, presets and files.

All values are SI: masses in kg, yaw inertias in kg m^2, lengths in m, cornering stiffness per
axle in N/rad. Names follow SAE 2003-01-1321 (Deng & Kang, 2003), Fig. 1.
"""

from __future__ import annotations

import json
import numbers
import os
from typing import Any, Dict, Mapping

from . import _core
from ._errors import ParameterError
from ._params_file import MAX_FILE_BYTES, _path, _short, line_of, read_fields  # noqa: F401 (MAX_FILE_BYTES: re-exported)

#: Field name -> (unit, meaning), in the paper's order.
FIELDS: Dict[str, tuple] = {
    "m1": ("kg", "vehicle mass"),
    "Iz1": ("kg m^2", "vehicle yaw moment of inertia"),
    "a1": ("m", "vehicle CG to front axle"),
    "b1": ("m", "vehicle CG to rear axle"),
    "c": ("m", "vehicle CG to hitch point"),
    "m2": ("kg", "trailer mass"),
    "Iz2": ("kg m^2", "trailer yaw moment of inertia about its CG"),
    "a2": ("m", "trailer CG to hitch point"),
    "b2": ("m", "trailer CG to trailer axle (may be <= 0: CG at or behind the axle)"),
    "Cf": ("N/rad", "front axle cornering stiffness"),
    "Cr": ("N/rad", "rear axle cornering stiffness"),
    "Ct": ("N/rad", "trailer axle cornering stiffness"),
}


class Params:
    """An immutable, validated parameter set of the car-trailer model (SI units).

    Parameters
    ----------
    m1, Iz1, a1, b1, c : float
        Vehicle mass [kg], yaw inertia [kg m^2], CG to front axle, CG to rear axle and CG to
        hitch [m]. All must be finite and > 0.
    m2, Iz2, a2, b2 : float
        Trailer mass [kg], yaw inertia about its CG [kg m^2], CG to hitch and CG to axle [m].
        ``m2``, ``Iz2``, ``a2`` must be > 0; ``b2`` may be zero or negative (CG at or behind
        the axle) as long as ``l2 = a2 + b2 > 0``.
    Cf, Cr, Ct : float
        Cornering stiffness per axle, front, rear and trailer [N/rad], > 0.

    Raises
    ------
    TypeError
        If a field is missing, unknown or not a real number.
    ParameterError
        (a ValueError) If a field is non-finite or out of its bound; the message names the field,
        its value and the bound, and so do the attributes ``field``, ``value`` and ``bound``.

    Examples
    --------
    >>> import hitchdyn
    >>> p = hitchdyn.nominal()
    >>> q = p.replace(m2=1500.0, Iz2=2375.0)
    >>> round(q.l2, 3)
    3.55
    """

    __slots__ = tuple(FIELDS) + ("_c",)

    def __init__(self, **fields: float) -> None:
        unknown = set(fields) - set(FIELDS)
        if unknown:
            raise TypeError(f"unknown parameter(s): {', '.join(sorted(unknown))}; "
                            f"the fields are {', '.join(FIELDS)}")
        missing = [k for k in FIELDS if k not in fields]
        if missing:
            raise TypeError(f"missing parameter(s): {', '.join(missing)}")
        values = {}
        for k in FIELDS:
            v = fields[k]
            values[k] = _real(v, k, FIELDS[k][0])
        c = _core.ParamsData(**values)  # validates; ValueError names the field and the bound
        for k, v in values.items():
            object.__setattr__(self, k, v)
        object.__setattr__(self, "_c", c)

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError(f"Params is immutable; use p.replace({name}=...) for a modified copy")

    def __delattr__(self, name: str) -> None:
        raise AttributeError("Params is immutable")

    @property
    def l1(self) -> float:
        """Vehicle wheelbase a1 + b1 [m]."""
        return self.a1 + self.b1

    @property
    def l2(self) -> float:
        """Hitch to trailer axle a2 + b2 [m]."""
        return self.a2 + self.b2

    def replace(self, **changes: float) -> "Params":
        """A copy with some fields changed (validated like a new set)."""
        d = self.to_dict()
        unknown = set(changes) - set(FIELDS)
        if unknown:
            raise TypeError(f"unknown parameter(s): {', '.join(sorted(unknown))}")
        d.update(changes)
        return Params(**d)

    def to_dict(self) -> Dict[str, float]:
        """The fields as a plain dict, in the paper's order (SI units)."""
        return {k: getattr(self, k) for k in FIELDS}

    def __repr__(self) -> str:
        inner = ", ".join(f"{k}={getattr(self, k):g}" for k in FIELDS)
        return f"Params({inner})"

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Params):
            return NotImplemented
        return self.to_dict() == other.to_dict()

    def __hash__(self) -> int:
        return hash(tuple(self.to_dict().values()))

    def __reduce__(self):
        return (_from_dict, (self.to_dict(),))

    # ------------------------------------------------------------------ files
    @classmethod
    def load(cls, path: "str | os.PathLike[str]") -> "Params":
        """Read a parameter set from a TOML or JSON file (by extension).

        The file holds the 12 fields either at top level or in a ``[params]`` table (not both),
        each a number in the SI unit of :data:`FIELDS`, and optionally ``name``, ``description``
        and ``source`` strings. A ``units`` table (at top level, or ``[params.units]``) may state
        the unit of any field; each stated unit must be the SI unit hitchdyn reads.

        The file must be a regular file named ``*.toml`` or ``*.json`` of at most
        :data:`MAX_FILE_BYTES` bytes; this is checked before any of it is read, so a FIFO or a
        device is refused at once.

        Raises
        ------
        ParameterError
            (a ValueError) for a bad field or unit (``field`` names it; the message gives the
            file, its line where it can, and the problem) and for a ``path`` that is not a regular
            ``.toml`` / ``.json`` file of at most :data:`MAX_FILE_BYTES` (``field == "path"``).
        HitchdynError
            (a ValueError) for a file that cannot be parsed (not UTF-8, a syntax error, nesting
            too deep, a key given twice) or that holds a key that is not read.
        FileNotFoundError, PermissionError
            When the file cannot be opened.
        """
        path, text, fields = read_fields(path, FIELDS)
        try:
            return cls(**fields)
        except ParameterError as e:
            raise ParameterError(f"{path}:{line_of(text, e.field)}: {e}", field=e.field, value=e.value,
                                 bound=e.bound) from None

    def save(self, path: "str | os.PathLike[str]") -> None:
        """Write the set to a TOML or JSON file (by extension), with units stated in the file."""
        path = _path(path)
        suffix = path.suffix.lower()
        d = self.to_dict()
        if suffix == ".json":
            obj = {"params": d, "units": {k: FIELDS[k][0] for k in FIELDS}}
            path.write_text(json.dumps(obj, indent=2) + "\n", encoding="utf-8")
        elif suffix == ".toml":
            lines = ["# hitchdyn parameter set (SAE 2003-01-1321 names), SI units", "[params]"]
            lines += [f"{k} = {_toml_float(v)}  # [{FIELDS[k][0]}] {FIELDS[k][1]}" for k, v in d.items()]
            lines += ["", "[units]"] + [f'{k} = "{FIELDS[k][0]}"' for k in FIELDS]
            path.write_text("\n".join(lines) + "\n", encoding="utf-8")
        else:
            raise ValueError(f"{path}: unknown file type {suffix!r}; use .toml or .json")


def _real(v: Any, name: str, unit: str = "") -> float:
    """A real scalar argument as a float: TypeError naming ``name`` for a non-number (or a bool),
    ValueError naming it for a number beyond the range of a double (a huge int); the value itself
    (finite, bounds) is checked by the caller."""
    tv = type(v)
    if tv is float:  # the common case, without the abstract-base-class check (a bool is never a float)
        return v
    if tv is not int and (tv is bool or not isinstance(v, numbers.Real)):
        raise TypeError(f"{name} must be a real number{f' [{unit}]' if unit else ''}, got {type(v).__name__}")
    try:
        return float(v)
    except OverflowError:
        raise ParameterError(f"{name} = {_short(v)} is invalid: beyond the range of a double, must be finite",
                             field=name, value=v, bound="finite") from None


def _from_dict(d: Mapping[str, float]) -> Params:
    return Params(**d)


def _toml_float(v: float) -> str:
    r = repr(float(v))
    return r if ("." in r or "e" in r or "inf" in r or "nan" in r) else r + ".0"


# ---------------------------------------------------------------------- presets
# The paper does not publish its parameter values. These sets are typical values for a mid-size
# car and caravans, chosen by us (not measured, not from a source), and said so wherever shown:
# car: 1800 kg, wheelbase 2.8 m, hitch 1.05 m behind the rear axle, per-axle cornering stiffness
# 160/180 kN/rad (about 80-90 kN/rad per tyre); caravans: hitch-to-axle 3.55 m, nose weight
# m2 b2 / l2 of about 10 % of the trailer's weight for the nominal loading, radius of gyration
# about 1.26 m, trailer axle 120 kN/rad.
_CAR = dict(m1=1800.0, Iz1=3000.0, a1=1.25, b1=1.55, c=2.6, Cf=160000.0, Cr=180000.0)

# ---------------------------------------------------------------------- caravans loaded as recommended
# Two caravans whose open-loop snaking speed lies within normal towing speeds, every value inside a
# published range:
# * nose load 5 % and 7 % of the caravan's laden weight: the NCC Caravan Towing Guide (National
#   Caravan Council, UK) recommends "in the region of 5 % to 7 % of the actual laden weight";
# * caravan mass 1400 kg and 1600 kg behind an 1800 kg car: 78 % and 89 % of the car's mass, around
#   the towing guides' 85 % guideline for the laden caravan against the car (100 % the limit);
# * cornering stiffness per unit axle load 8.6 /rad (0.15 /deg) for the car's and the caravan's
#   radial tyres: Gillespie, Fundamentals of Vehicle Dynamics (SAE, 1992), pp. 347-355, gives about
#   15 % of the load per degree for radial tyres (11-19 %); the static axle loads include the nose load;
# * yaw radius of gyration 2.0 m: the caravan body of 7 m as a uniform box, L / sqrt(12) = 2.02 m (no
#   measured caravan inertia was at hand; equipment at the body's ends makes the true value larger);
# * hitch to axle 4.3 m: a 7 m body with about 1 m of drawbar and the axle just behind mid-body.
# The car keeps the nominal car's masses and dimensions.
_SNAKING_SOURCE = ("nose load: NCC Caravan Towing Guide (5-7 % of laden weight); mass: the towing guides' 85 % "
                   "guideline; tyre cornering stiffness 0.15 /deg of axle load: Gillespie, Fundamentals of Vehicle "
                   "Dynamics (SAE 1992) pp. 347-355; yaw radius of gyration: a 7 m body as a uniform box (L / sqrt 12)")
_TYRE_PER_LOAD = 0.15 * 180.0 / 3.141592653589793  # [1/rad], Gillespie's 15 % of the load per degree
_G = 9.81  # [m/s^2]


def _loaded_caravan(m2: float, k2: float, l2: float, nose: float) -> Dict[str, float]:
    """The nominal car's body towing a caravan of mass m2 [kg], yaw radius of gyration k2 [m], hitch to
    axle l2 [m] and nose load ``nose`` (fraction of its weight), with every axle's cornering stiffness
    _TYRE_PER_LOAD times its static load (the nose load moves load from the car's front axle to its
    rear axle by the lever of the hitch behind the rear axle)."""
    car = dict(_CAR)
    b2 = nose * l2
    n = nose * m2 * _G                                   # nose load [N]
    l1 = car["a1"] + car["b1"]
    overhang = car["c"] - car["b1"]                      # hitch behind the rear axle [m]
    front = car["m1"] * _G * car["b1"] / l1 - n * overhang / l1
    rear = car["m1"] * _G * car["a1"] / l1 + n * (l1 + overhang) / l1
    trailer = m2 * _G - n
    car.update(Cf=_TYRE_PER_LOAD * front, Cr=_TYRE_PER_LOAD * rear)
    return dict(car, m2=m2, Iz2=m2 * k2 * k2, a2=l2 - b2, b2=b2, Ct=_TYRE_PER_LOAD * trailer)


_PRESETS: Dict[str, Dict[str, Any]] = {
    "nominal": dict(
        description="mid-size car with a 1200 kg caravan, nose weight about 10 % (typical values)",
        source="typical values chosen for hitchdyn; the paper gives none",
        params=dict(_CAR, m2=1200.0, Iz2=1900.0, a2=3.2, b2=0.35, Ct=120000.0),
    ),
    "light_trailer": dict(
        description="the car with a 600 kg box trailer, short and near-balanced (typical values)",
        source="typical values chosen for hitchdyn",
        params=dict(_CAR, m2=600.0, Iz2=500.0, a2=2.2, b2=0.3, Ct=80000.0),
    ),
    "heavy_caravan": dict(
        description="the car with a 1800 kg twin-axle caravan, nose weight about 7 % (typical values)",
        source="typical values chosen for hitchdyn",
        params=dict(_CAR, m2=1800.0, Iz2=3600.0, a2=3.9, b2=0.3, Ct=200000.0),
    ),
    "rear_loaded": dict(
        description="the nominal caravan with its load moved behind the axle: CG 0.1 m behind the axle (typical values)",
        source="typical values chosen for hitchdyn",
        params=dict(_CAR, m2=1200.0, Iz2=2100.0, a2=3.65, b2=-0.1, Ct=120000.0),
    ),
    "caravan_single_axle": dict(
        description="the nominal car's body with touring tyres and a 1400 kg single-axle caravan (7 m body), "
                    "nose load 5 %: snakes at about 113 km/h",
        source=_SNAKING_SOURCE,
        params=_loaded_caravan(m2=1400.0, k2=2.0, l2=4.3, nose=0.05),
    ),
    "caravan_twin_axle": dict(
        description="the nominal car's body with touring tyres and a 1600 kg twin-axle caravan (7 m body), "
                    "nose load 7 %: snakes at about 123 km/h",
        source=_SNAKING_SOURCE,
        params=_loaded_caravan(m2=1600.0, k2=2.0, l2=4.3, nose=0.07),
    ),
}


def nominal() -> Params:
    """The nominal car and caravan of hitchdyn (SI units).

    The paper does not publish its parameter values, so these are **typical values** chosen for
    hitchdyn, not measurements and not from a source: a mid-size car (m1 = 1800 kg,
    Iz1 = 3000 kg m^2, a1 = 1.25 m, b1 = 1.55 m, hitch c = 2.6 m behind the CG,
    Cf = 160 kN/rad, Cr = 180 kN/rad per axle) towing a 1200 kg caravan (Iz2 = 1900 kg m^2,
    a2 = 3.2 m, b2 = 0.35 m, so l2 = 3.55 m and a nose weight of about 10 %,
    Ct = 120 kN/rad). With them the combination is stable at 120 km/h with a lightly damped
    trailer mode, as in the paper's Fig. 2.
    """
    return Params(**_PRESETS["nominal"]["params"])


def presets() -> Dict[str, Params]:
    """The named parameter sets: ``nominal``, ``light_trailer``, ``heavy_caravan``, ``rear_loaded``.

    All are typical values chosen for hitchdyn (see :func:`preset_info` for each one's
    description and source); ``presets()["nominal"] == nominal()``.
    """
    return {k: Params(**v["params"]) for k, v in _PRESETS.items()}


def preset_info(name: str) -> Dict[str, str]:
    """Description and source of a preset."""
    if not isinstance(name, str) or name not in _PRESETS:
        raise ValueError(f"name = {name!r} is not a preset; the presets are {', '.join(_PRESETS)}")
    v = _PRESETS[name]
    return {"description": v["description"], "source": v["source"]}


def _check_speed(u: Any, name: str = "u") -> float:
    """A forward speed [m/s] as a float for the core, which checks its bound (finite, >= MIN_SPEED) and
    words it; here only the type (TypeError naming ``name`` for a non-number)."""
    if type(u) is float:
        return u
    return _real(u, name, "m/s")
