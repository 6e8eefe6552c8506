"""Reading a parameter file: the checks on the path and the size before anything is read, the
TOML / JSON parse, the layout (fields at top level or in a ``[params]`` table, a ``units`` table)
and the values, each refusal naming the file, its line where it can, and the field."""

from __future__ import annotations

import json
import numbers
import os
import stat
import sys
from pathlib import Path
from typing import Any, Dict, Mapping, Tuple

from ._errors import HitchdynError, ParameterError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib


def _path(path: Any) -> Path:
    if not isinstance(path, (str, os.PathLike)):
        raise TypeError(f"path must be a str or os.PathLike, got {type(path).__name__}")
    return Path(path)


#: Largest parameter file :meth:`Params.load` reads [bytes] (1 MiB); a larger file is refused unread.
MAX_FILE_BYTES: int = 1 << 20

# keys of a parameter file that are not fields: read (units) or allowed as notes
_META = frozenset({"units", "name", "description", "source"})
_SUFFIXES = (".toml", ".json")


def _read_limited(path: Path) -> str:
    """The text of a parameter file, after checking, before reading anything, that ``path`` names a
    regular ``.toml`` / ``.json`` file of at most MAX_FILE_BYTES (ParameterError naming ``path``
    otherwise). The file is opened without blocking (a FIFO never blocks) and read up to the cap
    (a file growing meanwhile is refused too)."""
    suffix = path.suffix.lower()
    if suffix not in _SUFFIXES:
        raise ParameterError(f"{path}: unknown file type {suffix!r}; use .toml or .json",
                             field="path", value=str(path), bound="a .toml or .json file")
    st = os.stat(path)  # FileNotFoundError / PermissionError as they are
    _regular(path, st)
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_BINARY", 0)
    fd = os.open(path, flags)
    try:
        _regular(path, os.fstat(fd))  # the file opened is the one checked
        chunks, size = [], 0
        while size <= MAX_FILE_BYTES:
            b = os.read(fd, MAX_FILE_BYTES + 1 - size)
            if not b:
                break
            chunks.append(b)
            size += len(b)
    finally:
        os.close(fd)
    if size > MAX_FILE_BYTES:  # grew after the check
        _too_large(path, size, exact=False)
    try:
        return b"".join(chunks).decode("utf-8")
    except UnicodeDecodeError as e:
        raise HitchdynError(f"{path}: cannot parse: not UTF-8 text ({e})") from None


def _regular(path: Path, st: os.stat_result) -> None:
    if not stat.S_ISREG(st.st_mode):
        kind = ("a directory" if stat.S_ISDIR(st.st_mode) else "a FIFO" if stat.S_ISFIFO(st.st_mode)
                else "a device" if (stat.S_ISCHR(st.st_mode) or stat.S_ISBLK(st.st_mode))
                else "a socket" if stat.S_ISSOCK(st.st_mode) else "not a regular file")
        raise ParameterError(f"{path}: is {kind}; path must name a regular file", field="path",
                             value=str(path), bound="a regular file")
    if st.st_size > MAX_FILE_BYTES:
        _too_large(path, st.st_size)


def _too_large(path: Path, size: int, exact: bool = True) -> None:
    raise ParameterError(f"{path}: the file holds {'' if exact else 'more than '}"
                         f"{size if exact else MAX_FILE_BYTES} bytes; a parameter file may hold at most {MAX_FILE_BYTES} bytes "
                         f"(hitchdyn.MAX_FILE_BYTES)", field="path", value=str(path),
                         bound=f"<= {MAX_FILE_BYTES} bytes")


class _DuplicateKey(Exception):
    pass


def _json_object(path: Path, text: str):
    """object_pairs_hook for json.loads: a dict, refusing a key given twice in one object."""
    def hook(pairs):
        d = {}
        for k, v in pairs:
            if k in d:
                raise _DuplicateKey(f"{path}:{line_of(text, k, units=True)}: key {k!r} is given twice; "
                                    f"each key may appear once")
            d[k] = v
        return d
    return hook


def _unit_key(u: str) -> str:
    return u.replace(" ", "")


def line_of(text: str, key: str, units: bool = False) -> int:
    """1-based line where `key` is assigned (the last such line if `units`), else 0."""
    hits = []
    for i, line in enumerate(text.splitlines(), 1):
        s = line.strip().lstrip('"')
        if s.startswith(key) and s[len(key):].lstrip().lstrip('"').lstrip()[:1] in ("=", ":"):
            hits.append(i)
    if not hits:
        return 0
    return hits[-1] if units else hits[0]


def _short(v: Any) -> str:
    s = repr(v)
    return s if len(s) <= 24 else s[:20] + "..."


def _parse(path: Path, text: str) -> Dict[str, Any]:
    """The file's top-level table (HitchdynError for a file that cannot be parsed or is not a table)."""
    suffix = path.suffix.lower()
    try:
        if suffix == ".toml":
            data = tomllib.loads(text)
        else:
            data = json.loads(text, object_pairs_hook=_json_object(path, text))
    except (tomllib.TOMLDecodeError, json.JSONDecodeError) as e:
        raise HitchdynError(f"{path}: cannot parse: {e}") from None
    except RecursionError:
        raise HitchdynError(f"{path}: cannot parse: values nested too deeply") from None
    except _DuplicateKey as e:
        raise HitchdynError(str(e)) from None
    except ValueError as e:  # e.g. an integer of more digits than Python converts
        raise HitchdynError(f"{path}: cannot parse: {e}") from None
    if not isinstance(data, dict):
        raise HitchdynError(f"{path}: expected a table of parameters at top level, got {type(data).__name__}")
    return data


def _params_table(path: Path, text: str, data: Dict[str, Any], spec: Mapping[str, tuple]) -> Dict[str, Any]:
    """The table holding the fields: ``[params]`` if present (then no field may stand at top level
    and no key there may be unknown), else the top level."""
    if "params" in data:
        params = data["params"]
        if not isinstance(params, dict):
            raise HitchdynError(f"{path}:{line_of(text, 'params')}: 'params' must be a table of parameters, "
                                f"got {type(params).__name__}")
        for k in data:
            if k in spec:
                raise ParameterError(f"{path}:{line_of(text, k)}: field {k!r} is given at top level and a "
                                     f"[params] table exists: it would be ignored; put every field in [params]",
                                     field=k, value=data[k], bound="inside [params]")
            if k not in _META and k != "params":
                raise HitchdynError(f"{path}:{line_of(text, k)}: unknown top-level key {k!r}: would be ignored; "
                                    f"the keys are params, units, {', '.join(sorted(_META - {'units'}))}")
    else:
        params = data
    return params


def _check_units(path: Path, text: str, data: Dict[str, Any], params: Dict[str, Any], spec: Mapping[str, tuple]) -> None:
    """Every unit stated (``units`` at top level, ``[params.units]``) must be the SI unit read."""
    tables = [("units", data.get("units"))]
    if params is not data:
        tables.append(("params.units", params.get("units")))
    for where, table in tables:
        if table is None:
            continue
        if not isinstance(table, dict):
            raise HitchdynError(f"{path}:{line_of(text, 'units', units=True)}: '{where}' must be a table of "
                                f"units, got {type(table).__name__}")
        for k, u in table.items():
            line = line_of(text, k, units=True)
            if k not in spec:
                raise ParameterError(f"{path}:{line}: unknown field {k!r} in '{where}'; the fields are "
                                     f"{', '.join(spec)}", field=k, value=u, bound="a field name")
            if not isinstance(u, str):
                raise ParameterError(f"{path}:{line}: the unit of field {k!r} in '{where}' must be a string, "
                                     f"got {_short(u)}", field=k, value=u, bound=repr(spec[k][0]))
            if _unit_key(u) != _unit_key(spec[k][0]):
                raise ParameterError(f"{path}:{line}: field {k!r} is stated in {u!r}; hitchdyn reads "
                                     f"{spec[k][0]!r} (SI): convert the value and state {spec[k][0]!r}",
                                     field=k, value=u, bound=repr(spec[k][0]))


def _values(path: Path, text: str, params: Dict[str, Any], spec: Mapping[str, tuple]) -> Dict[str, float]:
    """The fields as floats: every field present, a number, within the range of a double."""
    fields = {}
    for k, v in params.items():
        if k in _META:
            continue
        if k not in spec:
            raise ParameterError(f"{path}:{line_of(text, k)}: unknown field {k!r}; the fields are "
                                 f"{', '.join(spec)}", field=k, value=v, bound="a field name")
        if isinstance(v, bool) or not isinstance(v, numbers.Real):
            raise ParameterError(f"{path}:{line_of(text, k)}: field {k!r} must be a number in {spec[k][0]}, "
                                 f"got {_short(v)}", field=k, value=v, bound=f"a number in {spec[k][0]}")
        try:
            fields[k] = float(v)
        except OverflowError:
            raise ParameterError(f"{path}:{line_of(text, k)}: field {k!r} = {_short(v)} is beyond the range of "
                                 f"a double; must be a finite number in {spec[k][0]}", field=k, value=v,
                                 bound="finite") from None
    missing = [k for k in spec if k not in fields]
    if missing:
        raise ParameterError(f"{path}: missing field(s): {', '.join(missing)}", field=missing[0],
                             bound="present")
    return fields


def read_fields(path: Any, spec: Mapping[str, tuple]) -> Tuple[Path, str, Dict[str, float]]:
    """The path, the text and the fields (name -> float; ``spec``: name -> (unit, meaning)) of a
    parameter file, checked as :meth:`hitchdyn.Params.load` documents."""
    path = _path(path)
    text = _read_limited(path)
    data = _parse(path, text)
    params = _params_table(path, text, data, spec)
    _check_units(path, text, data, params, spec)
    return path, text, _values(path, text, params, spec)
