"""Load task and dataset-adapter modules from the pipeline's plugin folders.

The folders become the namespace packages `c2dex_tasks` and `c2dex_datasets` (never a
top-level `datasets`, which would shadow Hugging Face's package), so plugins may import
each other (`from c2dex_tasks._helpers import f`).
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
import types
from collections.abc import Callable
from pathlib import Path

from .errors import PipelineError

TASKS_PACKAGE = "c2dex_tasks"
DATASETS_PACKAGE = "c2dex_datasets"


def register(package: str, folder: Path) -> None:
    """Make `package` a namespace whose modules live in `folder` (idempotent)."""
    folder = str(Path(folder).resolve())
    mod = sys.modules.get(package)
    if mod is None:
        mod = types.ModuleType(package)
        mod.__path__ = [folder]  # type: ignore[attr-defined]
        sys.modules[package] = mod
    elif folder not in mod.__path__:
        # another pipeline in the same process (tests): its folder comes first
        mod.__path__.insert(0, folder)  # type: ignore[attr-defined]
        for name in [n for n in sys.modules if n.startswith(package + ".")]:
            del sys.modules[name]


def load_module(package: str, folder: Path, path: Path) -> types.ModuleType:
    register(package, folder)
    rel = Path(path).resolve().relative_to(Path(folder).resolve()).with_suffix("")
    name = ".".join([package, *rel.parts])
    try:
        return importlib.import_module(name)
    except ImportError as exc:
        raise PipelineError(f"{path}: cannot import: {exc}") from exc


def load_function(package: str, folder: Path, path: Path, func_name: str) -> Callable:
    module = load_module(package, folder, path)
    fn = getattr(module, func_name, None)
    if not callable(fn):
        raise PipelineError(f"{path}: no function '{func_name}'")
    return fn


def adapter_path(datasets_dir: Path, adapter: str) -> Path:
    path = Path(datasets_dir) / f"{adapter}.py"
    if not path.is_file():
        raise PipelineError(f"{path}: dataset adapter '{adapter}' not found")
    return path


def load_adapter(datasets_dir: Path, adapter: str) -> types.ModuleType:
    return load_module(DATASETS_PACKAGE, datasets_dir, adapter_path(datasets_dir, adapter))
