"""Nested parameter trees addressed by dotted keys, with type checks against the defaults."""

from __future__ import annotations

import copy
from collections.abc import Mapping
from typing import Any

import yaml

from .errors import PipelineError

_MISSING = object()  # sentinel: no default given


def flatten(tree: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Leaf values of a nested mapping under dotted keys (a leaf is anything but a mapping)."""
    out: dict[str, Any] = {}
    for key, value in tree.items():
        dotted = f"{prefix}{key}"
        if isinstance(value, Mapping) and value:
            out.update(flatten(value, dotted + "."))
        else:
            out[dotted] = value
    return out


def lookup(tree: Mapping[str, Any], dotted: str, default: Any = _MISSING) -> Any:
    """Value (leaf or subtree) at a dotted key; raises KeyError when absent and no default."""
    node: Any = tree
    for part in dotted.split("."):
        if not isinstance(node, Mapping) or part not in node:
            if default is _MISSING:
                raise KeyError(dotted)
            return default
        node = node[part]
    return node


def has_key(tree: Mapping[str, Any], dotted: str) -> bool:
    try:
        lookup(tree, dotted)
    except KeyError:
        return False
    return True


def assign(tree: dict[str, Any], dotted: str, value: Any) -> None:
    """Set a dotted key in place, creating intermediate mappings."""
    parts = dotted.split(".")
    node = tree
    for part in parts[:-1]:
        node = node.setdefault(part, {})
    node[parts[-1]] = value


def parse_value(text: str) -> Any:
    """A command-line value, read as YAML (so 0.5, true, [1, 2] and plain words all work)."""
    try:
        return yaml.safe_load(text) if text != "" else ""
    except yaml.YAMLError:
        return text


def type_name(value: Any) -> str:
    return {bool: "bool", int: "int", float: "float", str: "str", list: "list", dict: "mapping",
            type(None): "null"}.get(type(value), type(value).__name__)


def check_type(where: str, key: str, default: Any, value: Any) -> Any:
    """Return `value` coerced to the default's type (int → float only), or raise PipelineError."""
    if default is None or value is None:
        return value
    if isinstance(default, bool) or isinstance(value, bool):
        if isinstance(default, bool) and isinstance(value, bool):
            return value
    elif isinstance(default, float) and isinstance(value, int | float):
        return float(value)
    elif isinstance(default, int) and isinstance(value, int):
        return value
    elif isinstance(default, str) and isinstance(value, str):
        return value
    elif isinstance(default, list) and isinstance(value, list):
        return value
    elif isinstance(default, Mapping) and isinstance(value, Mapping):
        for sub, subvalue in value.items():
            if sub not in default:
                raise PipelineError(f"{where}: {key}.{sub}: unknown parameter")
            check_type(where, f"{key}.{sub}", default[sub], subvalue)
        return value
    raise PipelineError(
        f"{where}: {key}: expected {type_name(default)}, got {type_name(value)} {value!r}"
    )


def overlay(defaults: Mapping[str, Any], overrides: Mapping[str, Any], where: str) -> dict:
    """Defaults with dotted-key overrides applied, each checked for existence and type."""
    tree = copy.deepcopy(dict(defaults))
    for key, value in overrides.items():
        if not has_key(tree, key):
            raise PipelineError(f"{where}: {key}: unknown parameter")
        current = lookup(tree, key)
        value = check_type(where, key, current, value)
        if isinstance(current, Mapping) and isinstance(value, Mapping):
            for sub, subvalue in flatten(value).items():
                assign(tree, f"{key}.{sub}", subvalue)
        else:
            assign(tree, key, value)
    return tree
