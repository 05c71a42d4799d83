"""Code fingerprints by static analysis: a task function plus the project code it reaches.

The source is parsed, never imported, so `status` stays cheap even when tasks use torch.
Docstrings, comments and formatting do not count (the AST is hashed). From the task
function, names are followed through module-level definitions, `import`/`from … import`
statements and attribute chains on imported modules, into every module under the
project's roots (the `c2dex_flow` package and the pipeline's plugin folders). Code
outside the roots (numpy, torch, …) is not followed. Methods reached only through an
object whose class is never named in the reached code are not followed either.
"""

from __future__ import annotations

import ast
import hashlib
from dataclasses import dataclass, field
from pathlib import Path

from .errors import PipelineError


@dataclass
class _Module:
    name: str
    path: Path
    is_package: bool
    defs: dict[str, ast.AST] = field(default_factory=dict)          # top-level def/class/assign
    imports: dict[str, tuple[str, str | None]] = field(default_factory=dict)  # alias → (mod, attr)
    hashes: dict[str, str] = field(default_factory=dict)
    source_hash: str = ""


def _strip_docstrings(tree: ast.AST) -> ast.AST:
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef | ast.Module):
            body = node.body
            if (body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant)
                    and isinstance(body[0].value.value, str)):
                node.body = body[1:] or [ast.Pass()]
    return tree


def _node_hash(node: ast.AST) -> str:
    return hashlib.sha256(ast.dump(node, include_attributes=False).encode()).hexdigest()[:16]


def _referenced(node: ast.AST) -> list[tuple[str, ...]]:
    """Name chains a node loads: `a`, `a.b.c` → ("a",), ("a", "b", "c")."""
    chains: list[tuple[str, ...]] = []
    inner: set[int] = set()  # nodes inside a longer chain: `a` and `a.b` within `a.b.c`
    for sub in ast.walk(node):  # parents are visited before their children
        if isinstance(sub, ast.Attribute) and id(sub) not in inner:
            parts: list[str] = []
            cur: ast.AST = sub
            while isinstance(cur, ast.Attribute):
                parts.append(cur.attr)
                cur = cur.value
                inner.add(id(cur))
            if isinstance(cur, ast.Name):
                chains.append((cur.id, *reversed(parts)))
        elif isinstance(sub, ast.Name) and isinstance(sub.ctx, ast.Load) and id(sub) not in inner:
            chains.append((sub.id,))
    return chains


class CodeIndex:
    """Resolves modules under the project roots and fingerprints functions in them."""

    def __init__(self, roots: dict[str, Path]) -> None:
        # module prefix → folder holding that package's files, e.g. "c2dex_flow" → …/c2dex_flow
        self.roots = {k: Path(v).resolve() for k, v in roots.items()}
        self._by_path: dict[Path, _Module] = {}
        self._fingerprints: dict[tuple[Path, str], tuple[str, dict[str, str]]] = {}

    # -- modules ------------------------------------------------------------------------
    def module_name_for(self, path: Path) -> str | None:
        path = Path(path).resolve()
        for prefix, folder in self.roots.items():
            try:
                rel = path.relative_to(folder)
            except ValueError:
                continue
            parts = list(rel.with_suffix("").parts)
            if parts and parts[-1] == "__init__":
                parts = parts[:-1]
            return ".".join([prefix, *parts])
        return None

    def _file_for(self, modname: str) -> Path | None:
        prefix, _, rest = modname.partition(".")
        folder = self.roots.get(prefix)
        if folder is None:
            return None
        base = folder.joinpath(*rest.split(".")) if rest else folder
        for candidate in (base.with_suffix(".py"), base / "__init__.py"):
            if candidate.is_file():
                return candidate
        return None

    def _load(self, path: Path) -> _Module:
        path = path.resolve()
        if path in self._by_path:
            return self._by_path[path]
        try:
            source = path.read_text()
            tree = _strip_docstrings(ast.parse(source, filename=str(path)))
        except (OSError, SyntaxError) as exc:
            raise PipelineError(f"{path}: cannot parse for the code fingerprint: {exc}") from None
        name = self.module_name_for(path) or path.stem
        mod = _Module(name=name, path=path, is_package=path.name == "__init__.py",
                      source_hash=_node_hash(tree))
        package = name if mod.is_package else name.rpartition(".")[0]
        for stmt in tree.body:
            self._index_statement(mod, stmt, package)
        self._by_path[path] = mod
        return mod

    def _index_statement(self, mod: _Module, stmt: ast.stmt, package: str) -> None:
        if isinstance(stmt, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            mod.defs[stmt.name] = stmt
        elif isinstance(stmt, ast.Assign | ast.AnnAssign | ast.AugAssign):
            targets = stmt.targets if isinstance(stmt, ast.Assign) else [stmt.target]
            for target in targets:
                for sub in ast.walk(target):
                    if isinstance(sub, ast.Name):
                        mod.defs[sub.id] = stmt
        elif isinstance(stmt, ast.Import):
            for alias in stmt.names:
                if alias.asname:
                    mod.imports[alias.asname] = (alias.name, None)
                else:
                    top = alias.name.split(".")[0]
                    mod.imports[top] = (top, None)
        elif isinstance(stmt, ast.ImportFrom):
            base = stmt.module or ""
            if stmt.level:
                anchor = package.split(".")
                if stmt.level > 1:
                    anchor = anchor[: len(anchor) - (stmt.level - 1)]
                base = ".".join([*anchor, base] if base else anchor)
            for alias in stmt.names:
                if alias.name != "*":
                    mod.imports[alias.asname or alias.name] = (base, alias.name)
        elif isinstance(stmt, ast.If | ast.Try | ast.With):
            # conditional imports / definitions (e.g. TYPE_CHECKING, try: import …)
            for child in ast.iter_child_nodes(stmt):
                if isinstance(child, ast.stmt):
                    self._index_statement(mod, child, package)
            for handler in getattr(stmt, "handlers", []):
                for child in handler.body:
                    self._index_statement(mod, child, package)

    # -- fingerprints -------------------------------------------------------------------
    def fingerprint(self, path: Path, func_name: str) -> tuple[str, dict[str, str]]:
        """(digest, {qualified name: hash}) of a function and the project code it reaches."""
        cache_key = (Path(path).resolve(), func_name)
        if cache_key in self._fingerprints:
            return self._fingerprints[cache_key]
        mod = self._load(Path(path))
        if func_name not in mod.defs:
            raise PipelineError(f"{path}: no function '{func_name}' defined at module level")
        parts: dict[str, str] = {}
        stack: list[tuple[_Module, str]] = [(mod, func_name)]
        while stack:
            m, symbol = stack.pop()
            qual = f"{m.name}:{symbol}"
            if qual in parts:
                continue
            node = m.defs.get(symbol)
            if node is None:
                target = m.imports.get(symbol)
                parts[qual] = "import"
                if target is not None:
                    self._follow_import(target, (), stack, parts)
                continue
            parts[qual] = _node_hash(node)
            for chain in _referenced(node):
                self._follow(m, chain, stack, parts)
        digest = hashlib.sha256(
            "\n".join(f"{k}={v}" for k, v in sorted(parts.items())).encode()).hexdigest()[:24]
        self._fingerprints[cache_key] = (digest, parts)
        return digest, parts

    def _follow(self, m: _Module, chain: tuple[str, ...], stack: list, parts: dict) -> None:
        head = chain[0]
        if head in m.defs:
            stack.append((m, head))
        elif head in m.imports:
            self._follow_import(m.imports[head], chain[1:], stack, parts)

    def _follow_import(self, target: tuple[str, str | None], rest: tuple[str, ...],
                       stack: list, parts: dict) -> None:
        modname, attr = target
        if attr is not None:
            sub = self._file_for(f"{modname}.{attr}")
            if sub is not None:  # `from pkg import submodule`
                self._into_module(sub, rest, stack, parts)
                return
            file = self._file_for(modname)
            if file is not None:
                stack.append((self._load(file), attr))
            return
        self._into_module_by_name(modname, rest, stack, parts)

    def _into_module_by_name(self, modname: str, rest: tuple[str, ...], stack: list,
                             parts: dict) -> None:
        # `import a.b` then `a.b.f(...)`: walk down submodules as far as they exist
        names = [modname, *rest]
        for cut in range(len(names), 0, -1):
            file = self._file_for(".".join(names[:cut]))
            if file is not None:
                self._into_module(file, tuple(names[cut:]), stack, parts)
                return

    def _into_module(self, file: Path, rest: tuple[str, ...], stack: list, parts: dict) -> None:
        mod = self._load(file)
        if rest:
            self._follow(mod, rest, stack, parts)
        else:  # the module object itself is used: take all of it
            parts[f"{mod.name}:*"] = mod.source_hash

    def module_fingerprint(self, path: Path) -> str:
        """Digest of a whole module (for dataset adapters)."""
        return self._load(Path(path)).source_hash
