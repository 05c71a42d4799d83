"""Result tables for papers and notes: per-method means, Markdown and LaTeX (`tables.py`); and
sequence reports (docs/report.md): `scene`, `overlay`, `curves`, `plots`, `rrd`, `html`."""
