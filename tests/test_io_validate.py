"""Shared readers/checkers: symbolic shapes, finiteness, atomic writes, readers' one-line errors."""

from __future__ import annotations

import numpy as np
import pytest

from c2dex_flow.io.errors import FormatError
from c2dex_flow.io.validate import (
    ShapeChecker,
    atomic_save_npz,
    atomic_write_json,
    check_finite,
    read_json,
    read_npz,
    require_keys,
)


def test_shape_checker_binds_symbols_across_keys(tmp_path):
    shapes = ShapeChecker(tmp_path / "f.npz")
    shapes.check("a", np.zeros((2, 5, 3)), ("B", "T", 3))
    shapes.check("b", np.zeros((5, 2)), ("T", 2))
    assert shapes.value("T") == 5 and shapes.value("B") == 2
    with pytest.raises(FormatError) as err:
        shapes.check("c", np.zeros((2, 4)), ("B", "T"))
    assert str(err.value) == f"{tmp_path / 'f.npz'}: c has shape (2, 4), expected (B, T) with T=5 as in a"
    with pytest.raises(FormatError, match=r"d has shape \(3,\), expected \(4,\)$"):
        shapes.check("d", np.zeros(3), (4,))
    with pytest.raises(FormatError, match=r"e has shape \(\), expected \(T,\)$"):
        shapes.check("e", np.float64(1.0), ("T",))
    shapes.check("f", np.zeros((2, 5, 7, 1)), ("B", "T", ...))
    with pytest.raises(FormatError, match=r"g has shape \(2, 6\), expected \(B, T, \.\.\.\) with T=5 as in"):
        shapes.check("g", np.zeros((2, 6)), ("B", "T", ...))


def test_keys_and_finite_messages(tmp_path):
    with pytest.raises(FormatError, match=r"x: missing key b$"):
        require_keys(tmp_path / "x", {"a": 1}, ("a", "b"))
    values = np.zeros((2, 3, 4))
    values[1, 2, 0] = np.inf
    with pytest.raises(FormatError, match=r"v contains inf at track 1 frame 2$"):
        check_finite(tmp_path, "v", values, ("track", "frame"))


def test_atomic_writes_leave_no_temporaries(tmp_path):
    atomic_save_npz(tmp_path / "sub" / "a.npz", {"x": np.arange(3)})
    atomic_write_json(tmp_path / "sub" / "b.json", {"k": [1, 2]})
    assert sorted(p.name for p in (tmp_path / "sub").iterdir()) == ["a.npz", "b.json"]
    np.testing.assert_array_equal(read_npz(tmp_path / "sub" / "a.npz")["x"], np.arange(3))
    assert read_json(tmp_path / "sub" / "b.json") == {"k": [1, 2]}


def test_readers_on_bad_files(tmp_path):
    (tmp_path / "empty.npz").write_bytes(b"")
    with pytest.raises(FormatError, match=r"empty\.npz: not a readable npz archive"):
        read_npz(tmp_path / "empty.npz")
    with open(tmp_path / "single.npz", "wb") as handle:
        np.save(handle, np.zeros(3))
    with pytest.raises(FormatError, match=r"single\.npz: holds a single \.npy array, expected an \.npz"):
        read_npz(tmp_path / "single.npz")
    with pytest.raises(FormatError, match=r": is not a file$"):
        read_npz(tmp_path)
    (tmp_path / "latin.json").write_bytes(b'{"a": "\xe9"}')
    with pytest.raises(FormatError, match=r"latin\.json: not UTF-8 text"):
        read_json(tmp_path / "latin.json")
