"""Method tables: per-method means over sequences, written as Markdown and as a LaTeX `tabular`
fragment. The CSV form is the shared writer's (`flow.tables.write_csv`); this module only makes
the rows and the two typeset forms, so every table of the project looks the same.

A row is `[name, n, value, …]`: the method name, how many sequences it averages, and one mean
per column (NaN-free: a sequence whose value is NaN — e.g. no ground-truth contact — is left out
of that column's mean; a column with no value at all is NaN, typeset as "–").
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence

import numpy as np

Row = list  # [name: str, n: int, *means: float]

_LATEX_SPECIAL = {"\\": r"\textbackslash{}", "&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#",
                  "_": r"\_", "{": r"\{", "}": r"\}", "~": r"\textasciitilde{}",
                  "^": r"\textasciicircum{}"}


def method_means(per_seq: Mapping[str, Sequence[Mapping[str, float]]], columns: Sequence[str],
                 order: Iterable[str] = ()) -> list[Row]:
    """One row per method: [method, number of sequences, NaN-free mean of each column]. Methods
    named in `order` come first in that order, the others after, sorted."""
    first = [m for m in order if m in per_seq]
    names = first + sorted(m for m in per_seq if m not in first)
    rows: list[Row] = []
    for name in names:
        seqs = per_seq[name]
        if not seqs:
            raise ValueError(f"method '{name}': no sequences to average")
        means = []
        for col in columns:
            values = np.array([float(s[col]) for s in seqs], np.float64)
            finite = values[~np.isnan(values)]
            means.append(float(finite.mean()) if len(finite) else math.nan)
        rows.append([name, len(seqs), *means])
    return rows


def count_cell(k: int, n: int) -> str:
    """A success count in the paper's style: `26/45`."""
    if not 0 <= k <= n:
        raise ValueError(f"count {k} of {n}: expected 0 ≤ k ≤ n")
    return f"{k}/{n}"


def _cell(value: object, digits: int) -> str:
    if isinstance(value, float):
        return "–" if math.isnan(value) else f"{value:.{digits}f}"
    return str(value)


def markdown_table(header: Sequence[str], rows: Iterable[Row], caption: str, digits: int = 2) -> str:
    """A GitHub-flavoured Markdown table with its caption as the paragraph above it."""
    header = list(header)
    lines = [caption, "", "| " + " | ".join(header) + " |",
             "|" + "|".join(["---"] + ["---:"] * (len(header) - 1)) + "|"]
    for i, row in enumerate(rows):
        if len(row) != len(header):
            raise ValueError(f"markdown table: row {i} has {len(row)} cells, the header {len(header)}")
        lines.append("| " + " | ".join(_cell(v, digits).replace("|", r"\|") for v in row) + " |")
    return "\n".join(lines) + "\n"


def latex_escape(text: str) -> str:
    return "".join(_LATEX_SPECIAL.get(c, c) for c in text)


def latex_tabular(header: Sequence[str], rows: Iterable[Row], caption: str, digits: int = 2) -> str:
    """A LaTeX `tabular` fragment (no float, no packages: `\\hline` rules), the caption as the
    comment line above it (paste it into `\\caption{}`). Header cells are LaTeX already; row
    names are escaped."""
    header = list(header)
    lines = [f"% {' '.join(caption.split())}", r"\begin{tabular}{l" + "r" * (len(header) - 1) + "}",
             r"\hline", " & ".join(header) + r" \\", r"\hline"]
    for i, row in enumerate(rows):
        if len(row) != len(header):
            raise ValueError(f"latex table: row {i} has {len(row)} cells, the header {len(header)}")
        cells = [latex_escape(str(row[0]))] + [_cell(v, digits) for v in row[1:]]
        lines.append(" & ".join(c.replace("–", "--") for c in cells) + r" \\")
    lines += [r"\hline", r"\end{tabular}"]
    return "\n".join(lines) + "\n"
