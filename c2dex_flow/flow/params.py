"""Nested parameter trees addressed by dotted keys, with type checks against the defaults."""

from __future__ import annotations

import copy
import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import yaml

from c2dex_flow.hints import did_you_mean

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


class StrictLoader(yaml.SafeLoader):
    """YAML with two fixes over PyYAML's 1.1 rules: floats as YAML 1.2 reads them (`1e-3` is a
    float, not a string) and duplicate keys in a mapping are an error (not "last one wins")."""

    def construct_mapping(self, node, deep=False):  # noqa: ANN001 (PyYAML's signature)
        seen: dict[Any, int] = {}
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            line = key_node.start_mark.line + 1
            if key in seen:
                raise yaml.constructor.ConstructorError(
                    None, None, f"duplicate key {key!r} (first at line {seen[key]})", key_node.start_mark)
            seen[key] = line
        return super().construct_mapping(node, deep)


StrictLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"""^(?:[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?
                |[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN))$""", re.X),
    list("-+0123456789."))


def load_yaml(text: str) -> Any:
    """Parse YAML text with `StrictLoader` (raises yaml.YAMLError)."""
    return yaml.load(text, Loader=StrictLoader)  # noqa: S506 (a SafeLoader subclass)


def parse_value(text: str) -> Any:
    """A command-line value, read as YAML (so 0.5, 1e-3, true, [1, 2] and plain words all work)."""
    try:
        return load_yaml(text) if text != "" else ""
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
                raise PipelineError(f"{where}: {key}.{sub}: unknown parameter{did_you_mean(sub, default)}")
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
            raise PipelineError(f"{where}: {key}: unknown parameter{did_you_mean(key, flatten(tree))}")
        current = lookup(tree, key)
        value = check_type(where, key, current, value)
        if isinstance(current, Mapping) and isinstance(value, Mapping):
            for sub, subvalue in flatten(value).items():
                assign(tree, f"{key}.{sub}", subvalue)
        else:
            assign(tree, key, value)
    return tree


# ---------------------------------------------------------------- value checks (pipeline.yaml `checks:`)

CHECK_FIELDS = ("min", "max", "above", "below", "choices", "nullable")


@dataclass(frozen=True)
class Check:
    """Allowed values of one parameter: bounds (inclusive min/max, exclusive above/below) or
    choices; `nullable: true` also allows null (a setting that can be off)."""

    key: str
    min: float | None = None
    max: float | None = None
    above: float | None = None
    below: float | None = None
    choices: tuple[Any, ...] | None = None
    nullable: bool = False

    def problem(self, value: Any) -> str | None:
        """Why `value` is not allowed, or None."""
        if value is None and self.nullable:
            return None
        if self.choices is not None:
            if value not in self.choices:
                return f"must be one of {', '.join(map(str, self.choices))}, got {value!r}"
            return None
        if not isinstance(value, int | float) or isinstance(value, bool):
            return f"must be a number, got {type_name(value)} {value!r}"
        tests = ((self.min, value.__ge__, "≥"), (self.max, value.__le__, "≤"),
                 (self.above, value.__gt__, ">"), (self.below, value.__lt__, "<"))
        for bound, ok, text in tests:
            if bound is not None and not ok(bound):
                return f"must be {text} {bound:g}, got {value!r}"
        return None


def parse_checks(where: str, raw: Mapping[str, Any], params: Mapping[str, Any]) -> tuple[Check, ...]:
    """`checks: {hoi.iterations: {min: 1}, frames.image_format: {choices: [jpg, png]}}`."""
    out = []
    for key, spec in check_items(raw):
        if not has_key(params, key):
            raise PipelineError(f"{where}.{key}: unknown parameter")
        if not isinstance(spec, Mapping) or not spec or set(spec) - set(CHECK_FIELDS):
            raise PipelineError(f"{where}.{key}: expected a mapping of {', '.join(CHECK_FIELDS)}")
        for name, bound in spec.items():
            if name == "choices":
                if not isinstance(bound, list) or not bound:
                    raise PipelineError(f"{where}.{key}.choices: expected a non-empty list")
            elif name == "nullable":
                if not isinstance(bound, bool):
                    raise PipelineError(f"{where}.{key}.nullable: expected true or false, got {bound!r}")
            elif not isinstance(bound, int | float) or isinstance(bound, bool):
                raise PipelineError(f"{where}.{key}.{name}: expected a number, got {bound!r}")
        choices = spec.get("choices")
        out.append(Check(key, spec.get("min"), spec.get("max"), spec.get("above"), spec.get("below"),
                         None if choices is None else tuple(choices), bool(spec.get("nullable", False))))
    return tuple(out)


def check_items(raw: Mapping[str, Any]) -> list[tuple[str, Any]]:
    """(dotted key, spec) pairs; keys may be nested (`hoi: {lr: {above: 0}}`) or dotted."""
    out: list[tuple[str, Any]] = []
    for key, value in raw.items():
        if isinstance(value, Mapping) and value and not set(value) & set(CHECK_FIELDS):
            out.extend((f"{key}.{k}", v) for k, v in check_items(value))
        else:
            out.append((str(key), value))
    return out


def apply_checks(where: str, tree: Mapping[str, Any], checks: tuple[Check, ...]) -> None:
    """PipelineError `<where>: <key>: must be ≥ 1, got -5` naming every value a check refuses
    (`; `-separated, one line), so that one run shows all of them."""
    problems = []
    for check in checks:
        problem = check.problem(lookup(tree, check.key))
        if problem is not None:
            problems.append(f"{check.key}: {problem}")
    if problems:
        raise PipelineError(f"{where}: {'; '.join(problems)}")
