"""`results/<dataset>/index.html`: the dataset's tables and every sequence report, one static
page with relative links (it opens from disk, no server, no script).

Tables are read from the results folder as the table tasks exported them: a table's Markdown
form (caption + pipe table) when there is one, else its CSV. The known tables come first in
`KNOWN_TABLES` order (a missing one is named with the command that makes it); any other
table in the folder follows.
"""

from __future__ import annotations

import csv
import html
import json
import logging
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import quote

from c2dex_flow.io.validate import atomic_write_text
from c2dex_flow.metrics.execution import CALIBRATION

CALIBRATION_ROWS = (*CALIBRATION, "human", "truth")   # Tables I/IV, III, II

log = logging.getLogger(__name__)

#: (file stem, what it is, how to make it)
KNOWN_TABLES: tuple[tuple[str, str, str], ...] = (
    ("table_hoi", "HOI reconstruction (Table II)", "make table-hoi"),
    ("table_retarget", "Retargeting from the ground-truth HOI (Table III)", "make table-retarget"),
    ("table_e2e", "End-to-end execution", "make table-e2e"),
    ("table_ablation", "Ablations", "make table-ablation"),
    ("table_retarget_solved", "Retargeting from the solved HOI", "c2dex run retarget-metrics"),
    ("hoi_metrics", "HOI metrics per sequence", "make hoi-metrics"),
    ("rl_success", "Execution success per sequence", "make rl-eval"),
)


@dataclass
class SequenceEntry:
    seq: str
    variant: str
    folder: Path                                   # the report's folder (absolute)
    summary: dict = field(default_factory=dict)    # summary.json, if present


def _rel(target: Path, base: Path) -> str:
    import os

    return quote(Path(os.path.relpath(target, base)).as_posix())


def _row_html(cells: list[str], method_column: int) -> str:
    """A table row; a calibration row (`static`, `oracle`, `human`) set apart, so a reader sees
    at once whether a method beats doing nothing."""
    is_cal = len(cells) > method_column and cells[method_column].strip() in CALIBRATION_ROWS
    tr = "<tr class='calibration'>" if is_cal else "<tr>"
    return tr + "".join(f"<td>{html.escape(c)}</td>" for c in cells) + "</tr>"


def _table_html(header: list[str], rows: list[list[str]]) -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    method_column = header.index("method") if "method" in header else 0
    body = "".join(_row_html(r, method_column) for r in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _markdown_table(text: str) -> tuple[str, list[str], list[list[str]]] | None:
    """(caption, header, rows) of the first pipe table in a Markdown text, or None."""
    lines = text.splitlines()
    start = next((i for i, ln in enumerate(lines) if ln.lstrip().startswith("|")), None)
    if start is None:
        return None
    caption = " ".join(ln.strip() for ln in lines[:start] if ln.strip())

    def cells(line: str) -> list[str]:
        parts, cur, esc = [], "", False
        for ch in line.strip().strip("|"):
            if esc:
                cur, esc = cur + ch, False
            elif ch == "\\":
                esc = True
            elif ch == "|":
                parts.append(cur.strip())
                cur = ""
            else:
                cur += ch
        return parts + [cur.strip()]

    table = [ln for ln in lines[start:] if ln.lstrip().startswith("|")]
    if len(table) < 2:
        return None
    return caption, cells(table[0]), [cells(ln) for ln in table[2:]]


def table_section(folder: Path, stem: str) -> str | None:
    """HTML of the table `stem` in `folder` (Markdown form preferred, else CSV), or None."""
    md, csv_path = folder / f"{stem}.md", folder / f"{stem}.csv"
    if md.is_file():
        parsed = _markdown_table(md.read_text())
        if parsed is not None:
            caption, header, rows = parsed
            cap = f"<p class='caption'>{html.escape(caption)}</p>" if caption else ""
            link = f"<p class='src'><a href='{quote(md.name)}'>{md.name}</a></p>"
            return f"{cap}{_table_html(header, rows)}{link}"
    if csv_path.is_file():
        with csv_path.open(newline="") as f:
            rows = list(csv.reader(f))
        if rows:
            return f"{_table_html(rows[0], rows[1:])}<p class='src'><a href='{quote(csv_path.name)}'>" \
                   f"{csv_path.name}</a></p>"
    return None


STYLE = """body{font-family:sans-serif;margin:2em;max-width:1400px;color:#222}
table{border-collapse:collapse;margin:.5em 0;font-size:13px}td,th{border:1px solid #bbb;padding:3px 7px}
th{background:#eee}td{text-align:right}td:first-child{text-align:left}.caption{font-style:italic}
tr.calibration td{color:#555;font-style:italic;background:#f7f7f2}
.src,.note{color:#666;font-size:12px}.seq{border-top:1px solid #ccc;padding-top:1em;margin-top:1.5em}
.seq img{max-width:32%;vertical-align:top;margin-right:1%}video{max-width:48%;vertical-align:top}"""


def _fmt(v) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def sequence_section(entry: SequenceEntry, base: Path) -> str:
    f = entry.folder
    title = f"{entry.seq} [{entry.variant}]"
    parts = [f"<div class='seq' id='{html.escape(entry.seq)}_{html.escape(entry.variant)}'>",
             f"<h3>{html.escape(title)}</h3>"]
    links = []
    for name, label in (("overlay.mp4", "overlay video (mp4)"), ("overlay.webm", "overlay video (webm)"),
                        ("contacts.png", "contact heat map"), ("errors.png", "error curves"),
                        ("physics.png", "physics timeline"),
                        ("scene.rrd", "rerun recording (rerun scene.rrd)"), ("summary.json", "summary")):
        if (f / name).is_file():
            links.append(f"<a href='{_rel(f / name, base)}'>{html.escape(label)}</a>")
    parts.append("<p>" + " · ".join(links) + "</p>")
    if entry.summary:
        shown = {k: v for k, v in entry.summary.items() if not isinstance(v, dict | list)}
        parts.append(_table_html(list(shown), [[_fmt(v) for v in shown.values()]]))
    if (f / "overlay.webm").is_file():
        parts.append(f"<video controls loop muted src='{_rel(f / 'overlay.webm', base)}'></video>")
    for name in ("contacts.png", "errors.png", "physics.png"):
        if (f / name).is_file():
            parts.append(f"<a href='{_rel(f / name, base)}'><img src='{_rel(f / name, base)}' "
                         f"alt='{html.escape(name)}'></a>")
    parts.append("</div>")
    return "\n".join(parts)


def write_index(folder: Path | str, dataset: str, entries: list[SequenceEntry]) -> Path:
    """Write `folder`/index.html (the dataset's results folder) from its tables and `entries`."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    body = [f"<h1>C2Dex results: {html.escape(dataset)}</h1>", "<h2>Tables</h2>"]
    seen = set()
    for stem, what, how in KNOWN_TABLES:
        seen.add(stem)
        section = table_section(folder, stem)
        body.append(f"<h3>{html.escape(what)} <span class='src'>({html.escape(stem)})</span></h3>")
        body.append(section if section is not None else
                    f"<p class='note'>not made yet ({html.escape(how)})</p>")
    others = sorted({p.stem for p in folder.glob("*.csv")} | {p.stem for p in folder.glob("*.md")})
    for stem in others:
        if stem not in seen:
            section = table_section(folder, stem)
            if section is not None:
                body += [f"<h3>{html.escape(stem)}</h3>", section]
    body.append(f"<h2>Sequences ({len(entries)})</h2>")
    if not entries:
        body.append("<p class='note'>no sequence report yet (c2dex report)</p>")
    body.append("<ul>" + "".join(f"<li><a href='#{quote(e.seq)}_{quote(e.variant)}'>"
                                 f"{html.escape(e.seq)} [{html.escape(e.variant)}]</a></li>"
                                 for e in entries) + "</ul>")
    body += [sequence_section(e, folder) for e in entries]
    page = ("<!DOCTYPE html>\n<html><head><meta charset='utf-8'><title>C2Dex results: "
            f"{html.escape(dataset)}</title><style>{STYLE}</style></head><body>\n"
            + "\n".join(body) + "\n</body></html>\n")
    target = atomic_write_text(folder / "index.html", page)
    log.info("wrote %s (%d sequences)", target, len(entries))
    return target


def load_entry(seq: str, variant: str, folder: Path) -> SequenceEntry:
    summary = {}
    if (folder / "summary.json").is_file():
        try:
            summary = json.loads((folder / "summary.json").read_text())
        except json.JSONDecodeError:
            log.warning("%s: unreadable summary.json", folder)
    return SequenceEntry(seq, variant, folder, summary)
