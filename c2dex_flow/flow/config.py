"""Load and validate `pipeline.yaml`: datasets, params, variants, tasks, targets."""

from __future__ import annotations

import ast
import logging
import os
import string
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from c2dex_flow.hints import did_you_mean

from . import params as P
from .errors import PipelineError

SCOPES = ("sequence", "aggregate", "report", "global")
EXPORT_FIELDS = {"sequence": ("dataset", "variant", "seq", "task"),
                 "aggregate": ("dataset", "variant", "task"), "report": ("dataset", "variant", "task"),
                 "global": ("variant", "task")}
# which scopes a task of each scope may read: a `global` task (one artifact per parameter values
# and code, shared by every sequence, variant and dataset, e.g. a model trained once per robot
# hand) reads only global tasks; every other scope may read it
READABLE = {"sequence": ("sequence", "global"), "aggregate": ("sequence", "aggregate", "global"),
            "report": SCOPES, "global": ("global",)}
RESULTS_PREFIX = "results/"  # export templates start with it (or not): both land under paths.results
SOURCE = "source"  # the pseudo-input naming a sequence's raw files (from its dataset adapter)
BASE_VARIANT = "base"  # the implicit variant with no overlay

_log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Resources:
    cpu: float = 1.0
    gpu: float = 0.0


@dataclass(frozen=True)
class ParamCondition:
    """`params_when: {key: {other: value | [values]}}`: the declared parameter `key` is read (and
    enters the task's key) only where every `other` has one of its values — e.g. the C2Dex solve's
    settings under `retarget.method: c2dex` only, so the baselines' keys do not cover them."""

    key: str
    when: tuple[tuple[str, tuple[Any, ...]], ...]

    def holds(self, tree: Mapping[str, Any]) -> bool:
        return all(P.lookup(tree, other) in values for other, values in self.when)

    def describe(self, tree: Mapping[str, Any]) -> str:
        """"retarget.method is c2dex (here: anyteleop)" — why `key` is not read under `tree`."""
        parts = []
        for other, values in self.when:
            allowed = repr(values[0]) if len(values) == 1 else "one of " + ", ".join(map(repr, values))
            parts.append(f"{other} is {allowed} (here: {P.lookup(tree, other)!r})")
        return " and ".join(parts)


@dataclass(frozen=True)
class TaskSpec:
    """One task declaration: what it reads (inputs, parameter keys) and how to call it."""

    name: str
    module_path: Path
    func_name: str
    scope: str = "sequence"
    inputs: tuple[str, ...] = ()
    optional: tuple[str, ...] = ()  # inputs that may be unavailable (the task then sees None)
    # inputs read only where already computed (their artifact is in the store under the key they
    # would have): never computed for this task; their presence enters its key (Hamilton's OPTIONAL)
    if_computed: tuple[str, ...] = ()
    params: tuple[str, ...] = ()
    params_when: tuple[ParamCondition, ...] = ()  # declared params read only under some values
    resources: Resources = Resources()
    schema: int = 1
    version: str | None = None
    exports: tuple[tuple[str, str], ...] = ()  # (file in artifact, path template under root)
    doc: str = ""
    variants: tuple[str, ...] = ()  # report tasks: the variants it spans, whatever the run's

    @property
    def fn_ref(self) -> str:
        return f"{self.module_path}:{self.func_name}"


@dataclass(frozen=True)
class DatasetSpec:
    name: str
    adapter: str
    options: Mapping[str, Any]


@dataclass
class Pipeline:
    """A validated pipeline. Paths are absolute; tasks are in topological order."""

    path: Path
    root: Path
    datasets: dict[str, DatasetSpec]
    params: dict[str, Any]
    variants: dict[str, dict[str, Any]]
    tasks: dict[str, TaskSpec]
    targets: dict[str, tuple[str, ...]]
    tasks_dir: Path
    datasets_dir: Path
    cache_dir: Path
    results_dir: Path
    default_dataset: str | None = None
    default_variants: tuple[str, ...] = (BASE_VARIANT,)
    default_targets: tuple[str, ...] = ()  # what `c2dex run` runs when nothing is named
    overrides: dict[str, Any] = field(default_factory=dict)
    checks: tuple[P.Check, ...] = ()
    target_variants: dict[str, tuple[str, ...]] = field(default_factory=dict)  # a target's own defaults

    def variants_for(self, names: Sequence[str]) -> tuple[str, ...]:
        """The variants a run of `names` uses when no `--variant` is given: the union of the named
        targets' own `variants:` when every name is such a target, else `defaults.variants`."""
        names = list(names) or list(self.default_targets)
        if names and all(n in self.target_variants for n in names):
            return tuple(dict.fromkeys(v for n in names for v in self.target_variants[n]))
        return self.default_variants

    def export_target(self, template: str, **fields: str) -> Path:
        """Where an export lands: the template under `paths.results` (a leading `results/` is that
        folder), refused if it would leave it."""
        return export_target(self.path, self.results_dir, template, fields)

    def variant_params(self, variant: str) -> dict[str, Any]:
        """The full parameter tree of a variant (defaults + overrides + variant overlay)."""
        if variant not in self.variants:
            known = ", ".join(sorted(self.variants))
            raise PipelineError(f"{self.path}: unknown variant '{variant}'"
                                f"{did_you_mean(variant, self.variants)} (known: {known})")
        overlay = self.variants[variant]
        shadowed = sorted(k for k in self.overrides for v in overlay
                          if k == v or k.startswith(v + ".") or v.startswith(k + "."))
        if shadowed:  # the variant's own keys win: a --set of them changes only the other variants
            _log.warning("variant '%s' sets %s itself: --set does not change it there", variant,
                         ", ".join(shadowed))
        return P.overlay(self.params, overlay, f"{self.path}: variants.{variant}")

    def dataset(self, name: str | None) -> DatasetSpec:
        name = name or self.default_dataset
        if name is None or name not in self.datasets:
            known = ", ".join(sorted(self.datasets)) or "none declared"
            raise PipelineError(f"{self.path}: unknown dataset '{name}'{did_you_mean(name, self.datasets)} "
                                f"(known: {known})")
        return self.datasets[name]

    def expand_names(self, names: Sequence[str]) -> list[str]:
        if not names and self.default_targets:
            names = self.default_targets
        if not names:
            return list(self.tasks)
        out: list[str] = []
        for name in names:
            if name in self.targets:
                out.extend(self.targets[name])
            elif name in self.tasks:
                out.append(name)
            else:
                known = ", ".join(sorted(set(self.targets) | set(self.tasks)))
                raise PipelineError(f"{self.path}: unknown task or target '{name}'"
                                    f"{did_you_mean(name, [*self.tasks, *self.targets])} (known: {known})")
        return out

    def downstream(self, name: str) -> list[str]:
        """The tasks that read `name` (`if_computed:` readers included)."""
        return [t for t, spec in self.tasks.items() if name in spec.inputs]


def find_pipeline(start: Path | None = None) -> Path:
    """`$C2DEX_PIPELINE`, or the nearest `pipeline.yaml` from `start` (cwd) upwards."""
    env = os.environ.get("C2DEX_PIPELINE")
    if env:
        return Path(env)
    here = (start or Path.cwd()).resolve()
    for folder in (here, *here.parents):
        candidate = folder / "pipeline.yaml"
        if candidate.is_file():
            return candidate
    raise PipelineError(f"{here}: no pipeline.yaml here or above (pass --pipeline PATH)")


def load_pipeline(path: Path | str, overrides: Sequence[str] = ()) -> Pipeline:
    """Read, validate and apply `--set key=value` overrides (params or `datasets.<name>.<opt>`)."""
    path = Path(path).resolve()
    if not path.is_file():
        raise PipelineError(f"{path}: pipeline file not found")
    try:
        raw = P.load_yaml(path.read_text())
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" line {mark.line + 1}" if mark else ""
        raise PipelineError(f"{path}:{where} invalid YAML: {getattr(exc, 'problem', exc)}") from None
    return _build(path, raw or {}, overrides)


def _section(path: Path, raw: Mapping, name: str, default: Any) -> Any:
    value = raw.get(name, default)
    if value is None:
        value = default
    if not isinstance(value, type(default)):
        raise PipelineError(f"{path}: {name}: expected {P.type_name(default)}, "
                            f"got {P.type_name(value)}")
    return value


def _build(path: Path, raw: Mapping, overrides: Sequence[str]) -> Pipeline:
    if not isinstance(raw, Mapping):
        raise PipelineError(f"{path}: top level must be a mapping")
    allowed = {"paths", "datasets", "params", "variants", "tasks", "targets", "defaults", "checks"}
    for key in raw:
        if key not in allowed:
            raise PipelineError(f"{path}: {key}: unknown section (allowed: {', '.join(sorted(allowed))})")
    root = path.parent
    paths = _section(path, raw, "paths", {})
    folder = {k: (root / str(paths.get(k, k))).resolve()
              for k in ("tasks", "datasets", "cache", "results")}
    params = _section(path, raw, "params", {})
    raw_checks = _section(path, raw, "checks", {})
    P.apply_checks(f"{path}: params", params, P.parse_checks(f"{path}: checks", raw_checks, params))
    datasets = _parse_datasets(path, _section(path, raw, "datasets", {}))
    set_params, set_data = _parse_overrides(overrides)
    params = P.overlay(params, set_params, "--set")
    datasets = _apply_dataset_overrides(datasets, set_data)
    variants = _parse_variants(path, _section(path, raw, "variants", {}), params)
    checks = P.parse_checks(f"{path}: checks", raw_checks, params)
    P.apply_checks("--set", params, checks)
    for name, overlay in variants.items():
        P.apply_checks(f"{path}: variants.{name}", P.overlay(params, overlay, name), checks)
    tasks = _parse_tasks(path, _section(path, raw, "tasks", {}), params, folder, variants, checks)
    targets, target_variants = _parse_targets(path, _section(path, raw, "targets", {}), tasks, variants)
    defaults = _section(path, raw, "defaults", {})
    default_dataset = defaults.get("dataset", next(iter(datasets), None))
    if default_dataset is not None and default_dataset not in datasets:
        raise PipelineError(f"{path}: defaults.dataset: unknown dataset '{default_dataset}'")
    default_variants = defaults.get("variants", [BASE_VARIANT])
    if isinstance(default_variants, str):
        default_variants = [default_variants]
    for v in default_variants:
        if v not in variants:
            raise PipelineError(f"{path}: defaults.variants: unknown variant '{v}'")
    default_targets = defaults.get("targets", [])
    if isinstance(default_targets, str):
        default_targets = [default_targets]
    for t in default_targets:
        if t not in targets and t not in tasks:
            raise PipelineError(f"{path}: defaults.targets: unknown task or target '{t}'")
    unknown = set(defaults) - {"dataset", "variants", "targets"}
    if unknown:
        raise PipelineError(f"{path}: defaults.{sorted(unknown)[0]}: unknown field "
                            "(allowed: dataset, targets, variants)")
    return Pipeline(path=path, root=root, datasets=datasets, params=params, variants=variants,
                    tasks=tasks, targets=targets, tasks_dir=folder["tasks"],
                    datasets_dir=folder["datasets"], cache_dir=folder["cache"],
                    results_dir=folder["results"], default_dataset=default_dataset,
                    default_variants=tuple(default_variants),
                    default_targets=tuple(default_targets),
                    overrides={**set_params, **{f"datasets.{k}": v for k, v in set_data.items()}},
                    checks=checks, target_variants=target_variants)


def _parse_overrides(overrides: Sequence[str]) -> tuple[dict[str, Any], dict[str, Any]]:
    set_params: dict[str, Any] = {}
    set_data: dict[str, Any] = {}
    for item in overrides:
        if "=" not in item:
            raise PipelineError(f"--set: '{item}': expected KEY=VALUE")
        key, text = item.split("=", 1)
        key = key.strip()
        if not key:
            raise PipelineError(f"--set: '{item}': empty key")
        if key.startswith("datasets."):
            set_data[key[len("datasets."):]] = P.parse_value(text)
        else:
            set_params[key] = P.parse_value(text)
    return set_params, set_data


def _parse_datasets(path: Path, raw: Mapping) -> dict[str, DatasetSpec]:
    out: dict[str, DatasetSpec] = {}
    for name, spec in raw.items():
        if not isinstance(spec, Mapping) or "adapter" not in spec:
            raise PipelineError(f"{path}: datasets.{name}: needs an 'adapter' (module in datasets/)")
        options = {k: v for k, v in spec.items() if k != "adapter"}
        out[str(name)] = DatasetSpec(str(name), str(spec["adapter"]), options)
    return out


def _apply_dataset_overrides(datasets: dict[str, DatasetSpec],
                             set_data: Mapping[str, Any]) -> dict[str, DatasetSpec]:
    for dotted, value in set_data.items():
        name, _, option = dotted.partition(".")
        if name not in datasets:
            raise PipelineError(f"--set: datasets.{dotted}: unknown dataset '{name}'")
        if not option or option == "adapter":
            raise PipelineError(f"--set: datasets.{dotted}: name an option, e.g. datasets.{name}.root")
        spec = datasets[name]
        datasets[name] = DatasetSpec(name, spec.adapter, {**spec.options, option: value})
    return datasets


def _parse_variants(path: Path, raw: Mapping, params: Mapping) -> dict[str, dict[str, Any]]:
    variants: dict[str, dict[str, Any]] = {BASE_VARIANT: {}}
    for name, overlay in raw.items():
        overlay = overlay or {}
        if not isinstance(overlay, Mapping):
            raise PipelineError(f"{path}: variants.{name}: expected a mapping of parameter overrides")
        flat = P.flatten(overlay)
        P.overlay(params, flat, f"{path}: variants.{name}")  # validates keys and types
        variants[str(name)] = flat
    return variants


_TASK_KEYS = {"fn", "scope", "inputs", "optional", "if_computed", "params", "params_when", "resources",
              "schema", "version", "variants", "export", "doc"}


def _defines(module_path: Path, func_name: str) -> bool:
    """Whether the module defines (or imports) `func_name` at top level, read without importing it."""
    try:
        tree = ast.parse(module_path.read_text(), str(module_path))
    except (SyntaxError, UnicodeDecodeError, ValueError):
        return True  # the import reports it, with its line
    for node in tree.body:
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef) and node.name == func_name:
            return True
        if isinstance(node, ast.Import | ast.ImportFrom):
            if any((a.asname or a.name).split(".")[0] == func_name for a in node.names):
                return True
        if isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id == func_name
                                                for t in node.targets):
            return True
    return False


def export_target(pipeline_path: Path, results_dir: Path, template: str, fields: Mapping[str, str]) -> Path:
    """`template` formatted with `fields`, under `results_dir`; PipelineError if it leaves it."""
    rel = template[len(RESULTS_PREFIX):] if template.startswith(RESULTS_PREFIX) else template
    target = (results_dir / rel.format(**fields)).resolve()
    if target == results_dir or not target.is_relative_to(results_dir.resolve()):
        raise PipelineError(f"{pipeline_path}: export {template!r} with {dict(fields)} leaves "
                            f"the results folder {results_dir}")
    return target


def _check_export(where: str, scope: str, name: str, template: str) -> None:
    allowed = EXPORT_FIELDS[scope]
    if Path(name).is_absolute() or ".." in Path(name).parts:
        raise PipelineError(f"{where}: export file {name!r} must be a file inside the artifact")
    try:
        fields = [f for _, f, _, _ in string.Formatter().parse(template) if f is not None]
    except ValueError as exc:
        raise PipelineError(f"{where}: export {template!r}: bad template ({exc})") from None
    for f in fields:
        if f not in allowed:
            raise PipelineError(f"{where}: export {template!r}: unknown field {{{f}}} for a {scope} "
                                f"task (allowed: {', '.join('{' + a + '}' for a in allowed)})")
    rel = template[len(RESULTS_PREFIX):] if template.startswith(RESULTS_PREFIX) else template
    if Path(rel).is_absolute() or ".." in Path(rel).parts or not rel.strip():
        raise PipelineError(f"{where}: export {template!r} must be a path inside the results folder")


def _task_variants(where: str, decl: Mapping, scope: str, variants: Mapping) -> tuple[str, ...]:
    """A report task's own `variants:` (the variants it spans whatever the run's), checked."""
    if "variants" not in decl:
        return ()
    if scope != "report":
        raise PipelineError(f"{where}.variants: only report tasks span their own variants "
                            f"(this task's scope is {scope})")
    names = _str_list(where + ".variants", decl["variants"])
    if not names:
        raise PipelineError(f"{where}.variants: expected at least one variant")
    for v in names:
        if v not in variants:
            raise PipelineError(f"{where}.variants: unknown variant '{v}' "
                                f"(known: {', '.join(sorted(variants))})")
    return tuple(dict.fromkeys(names))


def _if_computed(where: str, decl: Mapping, inputs: Sequence[str],
                 optional: Sequence[str]) -> tuple[str, ...]:
    """`if_computed: [names]`: inputs of the task, read where computed, never computed for it."""
    names = _str_list(where + ".if_computed", decl.get("if_computed", []))
    for name in names:
        if name not in inputs or name == SOURCE:
            raise PipelineError(f"{where}.if_computed: '{name}' is not one of the task's inputs "
                                "(list it under inputs: too)")
        if name in optional:
            raise PipelineError(f"{where}.if_computed: '{name}' is also under optional: (an input read "
                                "if computed may be unavailable too: list it once, under if_computed:)")
    return tuple(dict.fromkeys(names))


def _declares(keys: Sequence[str], dotted: str) -> bool:
    return any(dotted == k or dotted.startswith(k + ".") for k in keys)


def _params_when(where: str, raw: Any, keys: Sequence[str], params: Mapping,
                 checks: Sequence[P.Check]) -> tuple[ParamCondition, ...]:
    """`params_when: {key: {other: value | [values]}}`, checked: `key` is a declared parameter,
    each `other` another declared one (its value decides what the key covers, so it is in the key
    itself), each value of the parameter's type and allowed by its `checks:`."""
    where = where + ".params_when"
    if raw is None:
        return ()
    if not isinstance(raw, Mapping):
        raise PipelineError(f"{where}: expected a mapping {{parameter: {{parameter: value or [values]}}}}")
    out = []
    for key, cond in raw.items():
        key = str(key)
        if key not in keys:
            raise PipelineError(f"{where}.{key}: not one of the task's params{did_you_mean(key, keys)}")
        if not isinstance(cond, Mapping) or not cond:
            raise PipelineError(f"{where}.{key}: expected a mapping {{parameter: value or [values]}}")
        when = []
        for other, values in cond.items():
            other = str(other)
            if other == key or other.startswith(key + ".") or key.startswith(other + "."):
                raise PipelineError(f"{where}.{key}.{other}: a parameter cannot decide whether it is read")
            if not P.has_key(params, other) or not _declares(keys, other):
                raise PipelineError(f"{where}.{key}.{other}: not one of the task's params (its value "
                                    f"decides what the key covers, so the key must cover it too)"
                                    f"{did_you_mean(other, keys)}")
            values = values if isinstance(values, list) else [values]
            default = P.lookup(params, other)
            if not values:
                raise PipelineError(f"{where}.{key}.{other}: expected a value or a non-empty list of values")
            for value in values:
                if isinstance(value, Mapping | list):
                    raise PipelineError(f"{where}.{key}.{other}: expected a value or a list of values")
                P.check_type(f"{where}.{key}", other, default, value)
                for check in checks:
                    problem = check.problem(value) if check.key == other else None
                    if problem is not None:
                        raise PipelineError(f"{where}.{key}.{other}: {problem}")
            when.append((other, tuple(values)))
        out.append(ParamCondition(key, tuple(when)))
    return tuple(out)


def _parse_tasks(path: Path, raw: Mapping, params: Mapping, folder: Mapping[str, Path], variants: Mapping,
                 checks: Sequence[P.Check] = ()) -> dict[str, TaskSpec]:
    tasks_dir = folder["tasks"]
    specs: dict[str, TaskSpec] = {}
    for name, decl in raw.items():
        where = f"{path}: tasks.{name}"
        if not isinstance(decl, Mapping):
            raise PipelineError(f"{where}: expected a mapping")
        for key in decl:
            if key not in _TASK_KEYS:
                allowed = ", ".join(sorted(_TASK_KEYS))
                raise PipelineError(f"{where}.{key}: unknown field (allowed: {allowed})")
        fn = decl.get("fn")
        if not isinstance(fn, str) or ":" not in fn:
            raise PipelineError(f"{where}.fn: expected 'tasks/<module>.py:<function>', got {fn!r}")
        file_part, func_name = fn.rsplit(":", 1)
        module_path = (path.parent / file_part).resolve()
        if not module_path.is_file():
            raise PipelineError(f"{where}.fn: {module_path}: no such file")
        if not module_path.is_relative_to(tasks_dir):
            raise PipelineError(f"{where}.fn: {module_path}: outside the tasks folder {tasks_dir} "
                                "(paths.tasks)")
        if not func_name.isidentifier() or not _defines(module_path, func_name):
            raise PipelineError(f"{where}.fn: {module_path}: no function '{func_name}'")
        scope = decl.get("scope", "sequence")
        if scope not in SCOPES:
            raise PipelineError(f"{where}.scope: expected one of {', '.join(SCOPES)}, got {scope!r}")
        inputs = _str_list(where + ".inputs", decl.get("inputs", []))
        optional = _str_list(where + ".optional", decl.get("optional", []))
        for name_ in optional:
            if name_ not in inputs or name_ == SOURCE:
                raise PipelineError(f"{where}.optional: '{name_}' is not one of the task's inputs")
        if_computed = _if_computed(where, decl, inputs, optional)
        keys = _str_list(where + ".params", decl.get("params", []))
        for key in keys:
            if not P.has_key(params, key):
                raise PipelineError(f"{where}.params: unknown parameter '{key}'"
                                    f"{did_you_mean(key, P.flatten(params))}")
        params_when = _params_when(where, decl.get("params_when"), keys, params, checks)
        res = decl.get("resources", {}) or {}
        if not isinstance(res, Mapping) or set(res) - {"cpu", "gpu"}:
            raise PipelineError(f"{where}.resources: expected {{cpu: N, gpu: N}}")
        for k, v in res.items():
            if not isinstance(v, int | float) or isinstance(v, bool) or v < 0:
                raise PipelineError(f"{where}.resources.{k}: expected a number ≥ 0, got {v!r}")
        schema = decl.get("schema", 1)
        if not isinstance(schema, int) or isinstance(schema, bool):
            raise PipelineError(f"{where}.schema: expected int, got {P.type_name(schema)}")
        version = decl.get("version")
        exports = decl.get("export", {}) or {}
        if not isinstance(exports, Mapping):
            raise PipelineError(f"{where}.export: expected a mapping file → results path")
        for file_name, template in exports.items():
            _check_export(f"{where}.export", scope, str(file_name), str(template))
        specs[str(name)] = TaskSpec(
            name=str(name), module_path=module_path, func_name=func_name, scope=scope,
            inputs=tuple(inputs), optional=tuple(optional), if_computed=if_computed, params=tuple(keys),
            params_when=params_when,
            resources=Resources(float(res.get("cpu", 1)), float(res.get("gpu", 0))),
            schema=schema, version=None if version is None else str(version),
            exports=tuple((str(k), str(v)) for k, v in exports.items()),
            doc=str(decl.get("doc", "")), variants=_task_variants(where, decl, scope, variants))
    _check_inputs(path, specs)
    order = _topological(path, specs)
    return {name: specs[name] for name in order}


def _str_list(where: str, value: Any) -> list[str]:
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise PipelineError(f"{where}: expected a list of names, got {value!r}")
    return value


def _check_inputs(path: Path, specs: Mapping[str, TaskSpec]) -> None:
    for name, spec in specs.items():
        for inp in spec.inputs:
            where = f"{path}: tasks.{name}.inputs"
            if inp == SOURCE:
                if spec.scope != "sequence":
                    raise PipelineError(f"{where}: '{SOURCE}' is only for sequence tasks")
                continue
            if inp not in specs:
                known = ", ".join(sorted(specs))
                raise PipelineError(f"{where}: unknown input '{inp}' (known tasks: {known}, {SOURCE})")
            up = specs[inp].scope
            if up not in READABLE[spec.scope]:
                article = "an" if spec.scope == "aggregate" else "a"
                raise PipelineError(f"{where}: {article} {spec.scope} task cannot read the {up} "
                                    f"task '{inp}'")


def _topological(path: Path, specs: Mapping[str, TaskSpec]) -> list[str]:
    order: list[str] = []
    state: dict[str, int] = {}  # 1 = on the stack, 2 = done

    def visit(name: str, trail: list[str]) -> None:
        if state.get(name) == 2:
            return
        if state.get(name) == 1:
            cycle = trail[trail.index(name):] + [name]
            raise PipelineError(f"{path}: tasks: cycle {' → '.join(cycle)}")
        state[name] = 1
        for inp in specs[name].inputs:
            if inp != SOURCE:
                visit(inp, trail + [name])
        state[name] = 2
        order.append(name)

    for name in specs:
        visit(name, [])
    return order


def _parse_targets(path: Path, raw: Mapping, tasks: Mapping[str, TaskSpec], variants: Mapping[str, Any],
                   ) -> tuple[dict[str, tuple[str, ...]], dict[str, tuple[str, ...]]]:
    """`name: [members]`, or `name: {tasks: [members], variants: [names]}` for a target that runs
    under its own default variants (a table over methods); returns (members, variants)."""
    out: dict[str, tuple[str, ...]] = {}
    own_variants: dict[str, tuple[str, ...]] = {}
    for name, members in raw.items():
        if name in tasks:
            raise PipelineError(f"{path}: targets.{name}: a target may not have a task's name "
                                "(it would hide the task)")
        if isinstance(members, Mapping):
            extra = set(members) - {"tasks", "variants"}
            if extra or "tasks" not in members:
                raise PipelineError(f"{path}: targets.{name}: expected a list of tasks or "
                                    "{tasks: [...], variants: [...]}")
            chosen = _str_list(f"{path}: targets.{name}.variants", members.get("variants", []))
            for v in chosen:
                if v not in variants:
                    raise PipelineError(f"{path}: targets.{name}.variants: unknown variant '{v}'")
            if chosen:
                own_variants[str(name)] = tuple(chosen)
            members = members["tasks"]
        members = _str_list(f"{path}: targets.{name}", members)
        for m in members:
            if m not in tasks and m not in raw:
                raise PipelineError(f"{path}: targets.{name}: unknown task '{m}'")
        out[str(name)] = tuple(members)
    # targets may name other targets: expand to task names
    def expand(name: str, seen: tuple[str, ...]) -> list[str]:
        if name in seen:
            raise PipelineError(f"{path}: targets: cycle {' → '.join(seen + (name,))}")
        result: list[str] = []
        for m in out[name]:
            result.extend(expand(m, seen + (name,)) if m in out and m not in tasks else [m])
        return result
    return {name: tuple(expand(name, ())) for name in out}, own_variants
