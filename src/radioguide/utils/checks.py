"""Type and range checks of dataclass fields read from user files (YAML, JSON).

A config written by hand may say ``max_steps: abc``, ``white_balance: [1.0]`` or
``step_deg: .nan``; :func:`check_fields` turns each into one :class:`~radioguide.errors.ConfigError`
naming the field, before anything runs or is written.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import types
import typing
from typing import Any

from radioguide.errors import ConfigError

__all__ = ["check_fields", "check_value", "yaml_numbers"]


def _type_name(tp: Any) -> str:
    if tp is type(None):
        return "null"
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        return " or ".join(_type_name(a) for a in typing.get_args(tp))
    if origin is tuple:
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return "a list of " + {str: "strings", float: "numbers", int: "integers"}.get(
                args[0], "values")
        return f"a list of {len(args)} numbers" if all(a is float for a in args) \
            else f"a list of {len(args)} values"
    if origin is not None:
        return {dict: "a mapping", list: "a list"}.get(origin, str(origin))
    return {int: "an integer", float: "a number", bool: "true or false", str: "a string",
            dict: "a mapping"}.get(tp, getattr(tp, "__name__", str(tp)))


def _matches(value: Any, tp: Any) -> bool:
    if tp is Any:
        return True
    if tp is type(None):
        return value is None
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        return any(_matches(value, a) for a in typing.get_args(tp))
    if origin is tuple:
        if not isinstance(value, tuple | list):
            return False
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return all(_matches(v, args[0]) for v in value)
        return len(value) == len(args) and all(_matches(v, a)
                                               for v, a in zip(value, args, strict=True))
    if origin in (list, dict):
        return isinstance(value, origin)
    if tp is bool:
        return isinstance(value, bool)
    if tp is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if tp is float:
        return (isinstance(value, int | float) and not isinstance(value, bool)
                and math.isfinite(value))
    if isinstance(tp, type):
        return isinstance(value, tp)
    return True


def check_value(value: Any, tp: Any, name: str) -> None:
    """Raise a one-line error unless ``value`` has the type ``tp`` (floats must be finite).

    Args:
        value: The value read from a file.
        tp: The annotation it must match (``int``, ``float | None``, ``tuple[float, float]``,
            ``tuple[str, ...]``, ``dict[str, Any]``, ...). ``bool`` is no ``int`` here.
        name: The field, for the message.

    Raises:
        ConfigError: ``"NAME must be TYPE, got VALUE"``.
    """
    if not _matches(value, tp):
        shown = repr(value)
        if len(shown) > 40:
            shown = shown[:37] + "..."
        finite = isinstance(value, float) and not math.isfinite(value)
        raise ConfigError(f"{name} must be {'a finite number' if finite else _type_name(tp)}, "
                          f"got {shown}")


def check_fields(obj: Any, prefix: str = "") -> None:
    """Check every field of a dataclass instance against its annotation.

    Args:
        obj: A dataclass instance (its module's annotations must resolve).
        prefix: Put before each field name in messages (e.g. ``"data."``).

    Raises:
        ConfigError: On the first field whose value does not match.
    """
    hints = typing.get_type_hints(type(obj))
    for f in dataclasses.fields(obj):
        check_value(getattr(obj, f.name), hints[f.name], f"{prefix}{f.name}")


def yaml_numbers(raw: dict[str, Any], cls: type) -> dict[str, Any]:
    """``raw`` with the strings PyYAML leaves for ``1e-3`` (YAML 1.1) read as numbers.

    PyYAML reads ``lr: 1e-3`` as the string ``"1e-3"`` (it wants ``1.0e-3``); a person means
    a number. Only fields annotated with ``float`` are converted, and only strings that parse.

    Args:
        raw: A parsed YAML mapping of ``cls``'s fields.
        cls: The dataclass it describes.

    Returns:
        A new mapping.
    """
    hints = typing.get_type_hints(cls)
    out = dict(raw)
    for key, value in raw.items():
        if isinstance(value, str) and key in hints and "float" in str(hints[key]):
            with contextlib.suppress(ValueError):
                out[key] = float(value)
    return out
