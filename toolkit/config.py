"""YAML configs validated into dataclasses, and ``--config`` / ``--set key.sub=value`` handling.

Every command takes ``--config FILE`` (a YAML mapping) and repeatable ``--set key.sub=value``
overrides. Precedence, lowest first: the dataclass defaults, the YAML file, explicit command-line
flags, ``--set``. Values given to ``--set`` are parsed as YAML scalars (``--set seed=3`` is an int,
``--set iou=raster`` a string, ``--set thresholds=[0.1,0.2]`` a list). Unknown keys are an error
naming the key and the valid ones, so a typo never silently does nothing.

Default configs ship inside the package (``toolkit/configs/``, read with :mod:`importlib.resources`;
the checkout's top-level ``configs/`` links to it), so an installed wheel run from any folder finds
them. Every command builds its config through :func:`build` (or :func:`resolve`, its argparse
form): the packaged default named for the command, replaced as a whole by the user's ``--config``
file when one is given, then flags, then ``--set``. A ``--config`` file that does not exist, is a
folder or is not a YAML mapping is a :class:`UserError` (exit 2).
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.resources
import math
import types
import typing
from pathlib import Path
from typing import Any, TypeVar

import yaml

from toolkit.errors import UserError

T = TypeVar("T")

#: every integer option fits a signed 32-bit int (OpenCV, Open3D and numpy seeds take no more)
INT_MIN, INT_MAX = -(2**31), 2**31 - 1

#: the field-metadata key holding a numeric option's declared ``(lo, hi)`` range
RANGE_KEY = "range"


#: the field-metadata key marking a ``[low, high]`` pair (two numbers, low <= high)
PAIR_KEY = "pair"
#: the field-metadata key holding a list option's required number of elements
LENGTH_KEY = "length"


def num(default, lo: float | None = None, hi: float | None = None, *, pair: bool = False,
        length: int | None = None, **field_kwargs):
    """A numeric config field with its declared range: ``sigma_px: float = num(1.5, 0, 50)``.

    The range is closed, ``lo <= value <= hi`` (None = unbounded on that side; integers stay
    within int32 and floats finite anyway). It is checked when the config is built
    (:func:`from_dict`), naming the key, for a scalar, each element of a list, and a value of an
    ``X | None`` field that is not None. Every int and float field of a config dataclass declares
    one (a test walks them all).

    Args:
        default: the default value (a list or tuple default is wrapped in a ``default_factory``).
        lo, hi: the bounds.
        pair: the value is a ``[low, high]`` range of its own: exactly two numbers, low <= high.
        length: a list option's required number of elements (``[x, y]``: 2).
        **field_kwargs: passed on to :func:`dataclasses.field`.
    """
    metadata = {**field_kwargs.pop("metadata", {}), RANGE_KEY: (lo, hi), PAIR_KEY: pair,
                LENGTH_KEY: 2 if pair else length}
    if isinstance(default, (list, tuple)):
        value = default
        return dataclasses.field(default_factory=lambda: type(value)(value), metadata=metadata, **field_kwargs)
    return dataclasses.field(default=default, metadata=metadata, **field_kwargs)


def declared_range(cls, name: str) -> tuple[float | None, float | None] | None:
    """The ``(lo, hi)`` range declared with :func:`num` for field ``name`` of ``cls``, or None."""
    for f in dataclasses.fields(cls):
        if f.name == name:
            return f.metadata.get(RANGE_KEY)
    raise KeyError(name)


def _check_pair(value, where: str) -> None:
    """Raise a UserError naming ``where`` unless ``value`` is ``[low, high]`` with low <= high."""
    if value[0] > value[1]:
        raise UserError(f"{where}: expected [low, high] with low <= high, got {_short(value)}")


def _check_range(value, bounds: tuple[float | None, float | None], where: str) -> None:
    """Raise a UserError naming ``where`` when a number (or a list's element) leaves ``bounds``."""
    if value is None:
        return
    if isinstance(value, (list, tuple)):
        for i, v in enumerate(value):
            _check_range(v, bounds, f"{where}[{i}]")
        return
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return
    lo, hi = bounds
    if (lo is not None and value < lo) or (hi is not None and value > hi):
        lo_s = "-inf" if lo is None else f"{lo:g}"
        hi_s = "inf" if hi is None else f"{hi:g}"
        raise UserError(f"{where}: {_short(value)} is outside its range [{lo_s}, {hi_s}]")


def packaged_config_dir():
    """The folder of configs shipped with the package (a :mod:`importlib.resources` Traversable)."""
    return importlib.resources.files("toolkit") / "configs"


def packaged_config_names() -> list[str]:
    """Names of every shipped config, e.g. ``["convert/edges", ..., "plan/features", "synth"]``."""
    names: list[str] = []

    def walk(node, prefix: str) -> None:
        for child in node.iterdir():
            if child.is_dir():
                walk(child, f"{prefix}{child.name}/")
            elif child.name.endswith(".yaml"):
                names.append(prefix + child.name[: -len(".yaml")])

    walk(packaged_config_dir(), "")
    return sorted(names)


def packaged_config(name: str):
    """The shipped config ``name`` (``"plan/features"``, ``"convert/edges"``, ``"synth"``).

    Raises:
        UserError: no shipped config has that name (the valid names are listed).
    """
    node = packaged_config_dir().joinpath(*f"{name}.yaml".split("/"))
    if not node.is_file():
        raise UserError(f"no shipped config {name!r}; shipped: {', '.join(packaged_config_names())}")
    return node


def load_yaml(path) -> dict[str, Any]:
    """Read a YAML mapping from a path or a packaged resource; an unreadable or non-mapping file
    is a UserError naming it."""
    p = path if hasattr(path, "read_text") and not isinstance(path, str) else Path(path)
    try:
        data = yaml.safe_load(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise UserError(f"{p}: config file not found") from None
    except IsADirectoryError:
        raise UserError(f"{p}: is a folder, not a config file") from None
    except UnicodeDecodeError:
        raise UserError(f"{p}: not UTF-8 text") from None
    except OSError as exc:
        raise UserError(f"{p}: cannot read ({exc.strerror or exc})") from None
    except yaml.YAMLError as exc:
        raise UserError(f"{p}: not valid YAML: {str(exc).splitlines()[0]}") from None
    except (ValueError, RecursionError) as exc:  # integers of thousands of digits, deep nesting
        raise UserError(f"{p}: not a usable YAML config ({type(exc).__name__}: {str(exc)[:80]})") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise UserError(f"{p}: a config must be a YAML mapping, got {type(data).__name__}")
    return data


def parse_override(item: str) -> tuple[list[str], Any]:
    """``"a.b=3"`` -> ``(["a", "b"], 3)``; the value is a YAML scalar/flow collection."""
    if "=" not in item:
        raise UserError(f"--set {item!r}: expected key=value")
    key, raw = item.split("=", 1)
    key = key.strip()
    if not key:
        raise UserError(f"--set {item!r}: empty key")
    try:
        value = yaml.safe_load(raw) if raw.strip() else ""
    except yaml.YAMLError:
        value = raw
    return key.split("."), value


def apply_overrides(data: dict[str, Any], overrides: list[str] | None) -> dict[str, Any]:
    """A copy of ``data`` with each ``key.sub=value`` override set (nested dicts created)."""
    out = _deepcopy(data)
    for item in overrides or []:
        keys, value = parse_override(item)
        _set_path(out, keys, value)
    return out


def _deepcopy(d):
    if isinstance(d, dict):
        return {k: _deepcopy(v) for k, v in d.items()}
    if isinstance(d, list):
        return [_deepcopy(v) for v in d]
    return d


def _is_dataclass_type(tp) -> bool:
    return isinstance(tp, type) and dataclasses.is_dataclass(tp)


class _KeyPath(str):
    """An error label that already names a key (``src: segment``): nested keys join with ``.``."""


def _child(where: str, name: str) -> _KeyPath:
    """``"file.yaml"`` + ``"segment"`` -> ``"file.yaml: segment"``; ``"file.yaml: segment"`` +
    ``"close_px"`` -> ``"file.yaml: segment.close_px"``."""
    return _KeyPath(f"{where}.{name}" if isinstance(where, _KeyPath) else f"{where}: {name}")


def from_dict(cls: type[T], data: dict[str, Any] | None, where: str = "config") -> T:
    """Build dataclass ``cls`` from a mapping, recursing into nested dataclass fields.

    Args:
        cls: the dataclass.
        data: the mapping (None = all defaults).
        where: where the mapping came from, for errors (a file, ``--set``); an error names it and
            the key: ``"file.yaml: segment.close_px: 1000 is outside its range [0, 100]"``.

    Raises:
        UserError: unknown keys (listing valid ones) or values of the wrong type or range.
    """
    data = data or {}
    if not isinstance(data, dict):
        raise UserError(f"{where}: expected a mapping, got {data!r}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    bad_keys = [k for k in data if not isinstance(k, str)]
    if bad_keys:
        raise UserError(f"{where}: keys must be names, got {bad_keys[0]!r}")
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise UserError(f"{where}: unknown key(s) {', '.join(unknown)}; valid: {', '.join(sorted(fields))}")
    kwargs = {}
    for name, value in data.items():
        tp = hints[name]
        key = _child(where, name)
        kwargs[name] = _coerce(tp, value, key)
        bounds = fields[name].metadata.get(RANGE_KEY)
        if bounds is not None:
            _check_range(kwargs[name], bounds, key)
        length = fields[name].metadata.get(LENGTH_KEY)
        if length is not None and kwargs[name] is not None and len(kwargs[name]) != length:
            raise UserError(f"{key}: expected {length} numbers, got {_short(kwargs[name])}")
        if fields[name].metadata.get(PAIR_KEY) and kwargs[name] is not None:
            _check_pair(kwargs[name], key)
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as exc:
        raise UserError(f"{where}: {exc}") from None


def _short(value) -> str:
    """``repr`` of a value, cut to 60 characters for error messages."""
    r = repr(value)
    return r if len(r) <= 60 else r[:57] + "..."


def _coerce(tp, value, where: str):
    origin = typing.get_origin(tp)
    if _is_dataclass_type(tp):
        return from_dict(tp, value, where)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if value is None:
            return None
        for a in args:
            try:
                return _coerce(a, value, where)
            except UserError:
                continue
        raise UserError(f"{where}: {_short(value)} does not match {tp}")
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise UserError(f"{where}: expected a number, got {_short(value)}")
        try:
            out = float(value)
        except OverflowError:
            raise UserError(f"{where}: {_short(value)} is out of range") from None
        if not math.isfinite(out):
            raise UserError(f"{where}: expected a finite number, got {_short(value)}")
        return out
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            if not (isinstance(value, float) and value.is_integer()):
                raise UserError(f"{where}: expected an integer, got {_short(value)}")
            value = int(value)
        if not INT_MIN <= value <= INT_MAX:
            raise UserError(f"{where}: {_short(value)} is out of range ({INT_MIN}..{INT_MAX})")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise UserError(f"{where}: expected true/false, got {_short(value)}")
        return value
    if tp is str:
        if not isinstance(value, (str, int, float)) or isinstance(value, bool):
            raise UserError(f"{where}: expected a string, got {_short(value)}")
        return str(value)
    if origin in (list, tuple):
        if not isinstance(value, (list, tuple)):
            raise UserError(f"{where}: expected a list, got {_short(value)}")
        (inner,) = typing.get_args(tp)[:1] or (Any,)
        items = [_coerce(inner, v, f"{where}[{i}]") if inner is not Any else v for i, v in enumerate(value)]
        return tuple(items) if origin is tuple else items
    return value


def to_dict(obj) -> dict[str, Any]:
    """Dataclass -> plain dict (tuples become lists), for saving resolved configs."""
    def conv(v):
        if dataclasses.is_dataclass(v):
            return {f.name: conv(getattr(v, f.name)) for f in dataclasses.fields(v)}
        if isinstance(v, (list, tuple)):
            return [conv(x) for x in v]
        if isinstance(v, dict):
            return {k: conv(x) for k, x in v.items()}
        if isinstance(v, Path):
            return str(v)
        return v
    return conv(obj)


def add_config_args(parser: argparse.ArgumentParser) -> None:
    """Add ``--config FILE`` and repeatable ``--set key=value`` to a command's parser."""
    parser.add_argument("--config", metavar="FILE", help="YAML file with options for this command")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="override one config value (repeatable), e.g. --set thresholds.iou=0.3")


def config_data(config_file: str | Path | None = None, default: str | None = None,
                section: str | None = None, sections_only: bool = False) -> tuple[dict[str, Any], str]:
    """The YAML mapping a command starts from, and where it came from (for error messages).

    Args:
        config_file: the user's ``--config`` file; it must exist (None = not given).
        default: the shipped config used when no file is given (``"plan/features"``), or None.
        section: when the user's file has this top-level key holding a mapping, only that
            mapping is used (one file can hold a section per planner for ``eval --planner``).
        sections_only: the file is read only for its ``section``; without one, ``default``
            applies (a file of sections for several planners).

    Returns:
        ``(data, where)``: ``where`` is the file's path or ``"<name> (shipped default)"``.
    """
    if config_file:
        data = load_yaml(config_file)
        if section and isinstance(data.get(section), dict):
            return data[section], f"{config_file} [{section}]"
        if not sections_only:
            return data, str(config_file)
    if default:
        return load_yaml(packaged_config(default)), f"{default} (shipped default)"
    return {}, "options"


def _set_path(data: dict[str, Any], keys: list[str], value: Any) -> None:
    """Set ``data[k0][k1]...[kn] = value`` in place, creating (or replacing non-dict) levels."""
    node = data
    for k in keys[:-1]:
        nxt = node.get(k)
        if not isinstance(nxt, dict):
            nxt = {}
            node[k] = nxt
        node = nxt
    node[keys[-1]] = value


def build(cls: type[T], *, default: str | None = None, config_file: str | Path | None = None,
          values: dict[str, Any] | None = None, overrides: list[str] | tuple[str, ...] | None = None,
          section: str | None = None, sections_only: bool = False) -> T:
    """The one config path: dataclass defaults < shipped ``default`` or the user's
    ``config_file`` < ``values`` (explicit flags; dotted keys, None = not given) < ``overrides``
    (``--set key.sub=value`` strings). ``section``, ``sections_only``: see :func:`config_data`.

    Raises:
        UserError: a missing/unreadable file, unknown keys or wrong types, naming the source
            (the file, or ``--set`` for an override).
    """
    data, where = config_data(config_file, default, section, sections_only)
    for key, value in (values or {}).items():
        if value is not None:
            _set_path(data, key.split("."), value)
    if overrides:
        data = apply_overrides(data, list(overrides))
        where = f"{where} or --set" if config_file else "--set"
    return from_dict(cls, data, where=where)


def resolve(cls: type[T], args: argparse.Namespace, cli_fields: dict[str, Any] | None = None,
            default: str | None = None) -> T:
    """:func:`build` from parsed arguments: ``args.config`` (``--config``) and ``args.overrides``
    (``--set``); ``cli_fields`` are the explicitly given flags (None = not given)."""
    return build(cls, default=default, config_file=getattr(args, "config", None), values=cli_fields,
                 overrides=getattr(args, "overrides", None))
