"""Typed dataclasses from config mappings: one builder that converts and checks every value by its field's
annotation, for the sim's parameters and the pipeline's stage settings alike (no hand casts)."""

from __future__ import annotations

import types
from collections.abc import Mapping, Sequence
from dataclasses import MISSING, fields, is_dataclass
from functools import cache
from typing import Any, Literal, TypeVar, Union, get_args, get_origin, get_type_hints

T = TypeVar("T")


def build_dataclass(cls: type[T], cfg: Mapping[str, Any], ignore: frozenset[str] = frozenset(),
                    where: str = "", **given: Any) -> T:
    """A `cls` from a config group: each field from its key in `cfg` (or from `given`), converted and checked
    by the field's annotation (int; float, an int accepted; bool; str; tuple[...] from a list; a nested
    dataclass from a mapping; `X | None`). A wrong value raises one ValueError naming its dotted key (under
    `where`), the value and the expected type; a missing key too. Unknown keys are an error (typos),
    `ignore`d ones (another reader's) are not."""
    prefix = f"{where}." if where else ""
    known = {f.name: f for f in fields(cls) if f.init}  # type: ignore[arg-type]
    unknown = set(cfg) - set(known) - ignore - set(given)
    if unknown:
        raise ValueError(f"{cls.__name__}: unknown keys {sorted(prefix + str(k) for k in unknown)}")
    hints = _hints(cls)  # type: ignore[arg-type]
    values = {}
    for name, spec in known.items():
        source = given if name in given else cfg
        if name in source:
            values[name] = _convert(source[name], hints[name], prefix + name)
        elif spec.default is MISSING and spec.default_factory is MISSING:
            raise ValueError(f"{prefix}{name}: missing ({cls.__name__} needs it)")
    return cls(**values)


@cache
def _hints(cls: type) -> dict[str, Any]:
    return get_type_hints(cls)  # the annotations are strings (`from __future__ import annotations`)


def _convert(value: Any, hint: Any, key: str) -> Any:
    """`value` as the type `hint` names, or a ValueError naming `key`."""
    origin, args = get_origin(hint), get_args(hint)
    if hint is Any:
        return value
    if origin in (Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        for option in (arg for arg in args if arg is not type(None)):
            try:
                return _convert(value, option, key)
            except ValueError:
                continue
    elif hint is bool or hint is str:
        if isinstance(value, hint):
            return value
    elif hint is int or hint is float:
        accepted = int if hint is int else (int, float)
        if isinstance(value, accepted) and not isinstance(value, bool):
            return hint(value)
    elif origin is Literal:
        if value in args:
            return value
    elif origin is tuple:
        if isinstance(value, Sequence) and not isinstance(value, str):
            items = list(value)
            item_hints = [args[0]] * len(items) if len(args) == 2 and args[1] is Ellipsis else list(args)
            if len(item_hints) == len(items):
                return tuple(_convert(item, item_hint, f"{key}[{index}]")
                             for index, (item, item_hint) in enumerate(zip(items, item_hints, strict=True)))
    elif origin is dict:
        if isinstance(value, Mapping):
            return {_convert(k, args[0], key): _convert(v, args[1], f"{key}.{k}") for k, v in value.items()}
    elif isinstance(hint, type) and is_dataclass(hint):
        if isinstance(value, hint):
            return value
        if isinstance(value, Mapping):
            return build_dataclass(hint, value, where=key)
    else:
        raise TypeError(f"{key}: no conversion from config to {hint!r}")
    raise ValueError(f"{key} = {value!r}: expected {_expected(hint)}")


def _expected(hint: Any) -> str:
    """The type `hint` in words, for error messages."""
    origin, args = get_origin(hint), get_args(hint)
    if origin in (Union, types.UnionType):
        return " or ".join("null" if arg is type(None) else _expected(arg) for arg in args)
    if origin is Literal:
        return "one of " + ", ".join(repr(arg) for arg in args)
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return f"a list of {_expected(args[0])}"
        return f"a list of {len(args)}: " + ", ".join(_expected(arg) for arg in args)
    if origin is dict:
        return "a mapping"
    if isinstance(hint, type) and is_dataclass(hint):
        return f"a mapping ({hint.__name__})"
    return {bool: "true or false", int: "an integer", float: "a number", str: "a string"}.get(hint, str(hint))
