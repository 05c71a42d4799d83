"""Static code fingerprints: callees are tracked, cosmetics are not."""

from __future__ import annotations

import textwrap

from c2dex_flow.flow.codehash import CodeIndex


def _project(tmp_path, files: dict[str, str]) -> CodeIndex:
    for rel, text in files.items():
        path = tmp_path / "pkg" / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(textwrap.dedent(text))
    return CodeIndex({"pkg": tmp_path / "pkg"})


FILES = {
    "__init__.py": "",
    "geo/__init__.py": "from .sdf import signed_distance\n",
    "geo/sdf.py": """
        SCALE = 2.0

        def _inner(x):
            return x * SCALE

        def signed_distance(x):
            return _inner(x) - 1
        """,
    "util.py": """
        class Solver:
            def step(self, x):
                return x + 1

        def unrelated():
            return 42
        """,
    "task.py": """
        from pkg import util
        from pkg.geo import signed_distance
        import numpy as np

        def run(ctx):
            '''Docstring.'''
            s = util.Solver()
            return np.sum(signed_distance(s.step(ctx)))
        """,
}


def _fp(tmp_path, files):
    return _project(tmp_path, files).fingerprint(tmp_path / "pkg/task.py", "run")


def test_reaches_helpers_through_reexports_constants_and_classes(tmp_path):
    digest, parts = _fp(tmp_path, FILES)
    assert {"pkg.task:run", "pkg.geo.sdf:signed_distance", "pkg.geo.sdf:_inner",
            "pkg.geo.sdf:SCALE", "pkg.util:Solver"} <= set(parts)
    assert "pkg.util:unrelated" not in parts


def test_each_reached_edit_changes_the_fingerprint(tmp_path):
    base, _ = _fp(tmp_path / "a", FILES)
    edits = [("geo/sdf.py", "SCALE = 2.0", "SCALE = 3.0"),
             ("geo/sdf.py", "return x * SCALE", "return x / SCALE"),
             ("util.py", "return x + 1", "return x + 2")]
    for i, (rel, old, new) in enumerate(edits):
        files = dict(FILES)
        files[rel] = files[rel].replace(old, new)
        assert _fp(tmp_path / f"e{i}", files)[0] != base, (rel, new)


def test_cosmetic_and_unreached_edits_do_not(tmp_path):
    base, _ = _fp(tmp_path / "a", FILES)
    files = dict(FILES)
    files["task.py"] = files["task.py"].replace("'''Docstring.'''", "'''Other words.'''  # hi")
    files["util.py"] = files["util.py"].replace("return 42", "return 43")
    files["geo/sdf.py"] = files["geo/sdf.py"].replace("x * SCALE", "x  *  SCALE  # comment")
    assert _fp(tmp_path / "b", files)[0] == base
