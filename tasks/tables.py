"""The paper's Tables I, II and IV as report tasks (Table III is `tasks/retarget.py`'s). Thin: the
per-sequence metrics come from the evaluation tasks; `c2dex_flow.report.tables` makes the rows
and typesets them. Each writes `<stem>.{csv,md,tex}`; success columns are fractions in the CSV
and counts in the paper's style (26/45) in the Markdown and LaTeX.
"""

import math

from c2dex_tasks.provenance import budget, budget_used, collect

from c2dex_flow.metrics.execution import CALIBRATION
from c2dex_flow.report.tables import count_cell, latex_tabular, markdown_table, method_means

E2E_METHODS = {"full": "c2dex", "kp_vector": "kp_vector", "kp_dexpilot": "kp_dexpilot"}   # Table I
ABLATION_METHODS = {"wo_cc": "wo_cc", "wo_lap": "wo_lap", "wo_cpl": "wo_cpl", "full": "full"}   # IV
HOI_METHODS = ("init", "wo_cc", "c2dex", "truth")   # II; truth: the ground-truth hand scored alike (floor)
E2E_COLUMNS = ("success_relaxed", "success_strict", "lifted", "carried_pct", "ate_pos_m", "ate_rot_rad")
E2E_COUNTS = ("success_relaxed", "success_strict", "lifted")   # typeset as k/n
HOI_COLUMNS = ("sd_cm", "pmpjpe_mm", "mpjpe_mm", "cd_cm2", "f5_pct", "contact_f1")
E2E_MD = ("method", "n", "success (0.10 m, 1.00 rad)", "success (0.10 m, 0.50 rad)", "lifted", "carried %",
          "ATE-pos (m)", "ATE-rot (rad)")
E2E_TEX = ("Method", "$n$", r"Succ.\ ($0.10$\,m, $1.00$\,rad)", r"Succ.\ ($0.10$\,m, $0.50$\,rad)",
           "Lifted", r"Carried (\%)", r"ATE$_t$ (m)", r"ATE$_R$ (rad)")
HOI_MD = ("method", "n", "SD (cm)", "P-MPJPE (mm)", "MPJPE (mm)", "CD (cm²)", "F@5 (%)", "contact F1")
HOI_TEX = ("Method", "$n$", "SD (cm)", "P-MPJPE (mm)", "MPJPE (mm)", r"CD (cm$^2$)", r"F@5 (\%)",
           r"Contact F$_1$")


def _caption(ctx, what: str, seqs: set[str], generators: set[str]) -> str:
    return (f"{what} on dataset '{ctx.dataset}' ({len(seqs)} sequences, generator "
            f"{', '.join(sorted(generators)) or 'unknown'}; {budget(ctx.params)}).")


def _write(ctx, stem: str, header_csv, header_md, header_tex, rows_csv, rows_typeset, caption, digits):
    ctx.out.write_csv(f"{stem}.csv", header_csv, rows_csv)
    ctx.out.path(f"{stem}.md").write_text(markdown_table(header_md, rows_typeset, caption, digits))
    ctx.out.path(f"{stem}.tex").write_text(latex_tabular(header_tex, rows_typeset, caption, digits))


def _calibration_rows(ctx, seqs: set[str]) -> dict[str, list[dict[str, float]]]:
    """The `static` and `oracle` rows (refined stage) of the table's own sequences."""
    t = ctx.input("calibration").table("calibration")
    rows: dict[str, list[dict[str, float]]] = {}
    for i, seq in enumerate(t["seq"]):
        if str(t["stage"][i]) == "rl" and str(seq) in seqs and str(t["method"][i]) in CALIBRATION:
            rows.setdefault(str(t["method"][i]), []).append({k: float(t[k][i]) for k in E2E_COLUMNS})
    return rows


def _success_table(ctx, methods: dict[str, str], stem: str, what: str) -> None:
    """Rows from `rl_refine`'s per-sequence metrics of each variant in `methods`, then the
    calibration rows (`static`: the object never moved; `oracle`: the true HOI retargeted and
    executed) on the same sequences."""
    per_seq, seqs, generators = collect(ctx.input("rl_refine"), lambda v, _: methods.get(v), E2E_COLUMNS,
                                        "metrics")
    missing = [m for m in methods.values() if m not in per_seq]
    if missing:
        raise ValueError(f"{stem}: no executed sequences for {', '.join(missing)} (run its variants)")
    per_seq.update(_calibration_rows(ctx, seqs))
    rows = method_means(per_seq, E2E_COLUMNS, order=[*methods.values(), *CALIBRATION])
    typeset = []
    for row in rows:
        name, n = row[0], row[1]
        cells = []
        for c in E2E_COUNTS:
            values = [s[c] for s in per_seq[name] if not math.isnan(s[c])]
            cells.append(count_cell(int(round(sum(values))), len(values)) if values else "–")
        typeset.append([name, n, *cells, *row[2 + len(E2E_COUNTS):]])
    caption = _caption(ctx, what, seqs, generators) + (
        " Success: the executed object trajectory's mean position error ≤ 0.10 m and mean rotation "
        "error ≤ the threshold; an invalid execution fails. Lifted: the object's peak rise is at least "
        "half the true one; carried %: truly held frames with the object within 3 cm and 30° of the "
        "truth. ATEs are means over valid executions. Calibration: static = the object never moved "
        "(what doing nothing scores); oracle = the true HOI through the same retargeting and physics. "
        f"Budget actually used: {budget_used(ctx.input('rl_refine'))}.")
    _write(ctx, stem, ["method", "n_seq", *E2E_COLUMNS], E2E_MD, E2E_TEX, rows, typeset, caption, 3)


def table_e2e(ctx):
    """Table I: end-to-end success of C2Dex against the keypoint pipelines (dex-retargeting's
    vector and DexPilot on the imported HOI), all followed by the same residual RL."""
    _success_table(ctx, E2E_METHODS, "table_e2e", "End-to-end execution (residual RL in MuJoCo)")


def table_ablation(ctx):
    """Table IV: w/o CC, w/o Lap, w/o CPL and the full method, end to end."""
    _success_table(ctx, ABLATION_METHODS, "table_ablation", "Ablations, end-to-end execution")


def table_hoi(ctx):
    """Table II: the imported estimate (`init`), w/o CC and C2Dex against the ground truth, and
    the ground-truth hand itself scored by the same functions (`truth`: the floor, e.g. its SD
    says whether the true grasp holds)."""
    names = {"full": "c2dex", "wo_cc": "wo_cc"}
    per_seq, seqs, generators = collect(ctx.input("hoi_eval"), lambda v, _: names.get(v), HOI_COLUMNS)
    init_seen: set[str] = set()
    for label, art in sorted(ctx.input("init_eval").items()):
        seq = label.split("/", 1)[1]
        if seq in init_seen:  # shared by the variants: one row per sequence
            continue
        init_seen.add(seq)
        t = art.table()
        for stage in ("init", "truth"):
            i = list(t["stage"]).index(stage)
            per_seq.setdefault(stage, []).append({k: float(t[k][i]) if k in t else float("nan")
                                                  for k in HOI_COLUMNS})
    missing = [m for m in HOI_METHODS if m not in per_seq]
    if missing:
        raise ValueError(f"table_hoi: no evaluated sequences for {', '.join(missing)} (run its variants)")
    rows = method_means(per_seq, HOI_COLUMNS, order=HOI_METHODS)
    caption = _caption(ctx, "HOI reconstruction against the ground truth", seqs, generators) + (
        " SD: simulation displacement; CD/F@5 of the object mesh; contact F1 of the hand's contacts "
        "with the true object (docs/metrics.md). The imported estimate has no contact targets: its F1 "
        "is that of the imported hand's own contacts. Calibration: truth = the ground-truth hand and "
        "object scored by the same functions (the floor; its SD says whether the true grasp holds).")
    _write(ctx, "table_hoi", ["method", "n_seq", *HOI_COLUMNS], HOI_MD, HOI_TEX, rows, rows, caption, 2)


__all__ = ["table_ablation", "table_e2e", "table_hoi"]
