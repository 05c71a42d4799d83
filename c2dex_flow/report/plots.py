"""Report pictures (matplotlib, Agg): the contact heat map on the object and the error curves."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from c2dex_flow.metrics.execution import LIFT_SHARE

from .curves import Curve, ErrorCurves, PhysicsTimeline

VIEWS = ((20, -60), (20, 30), (80, -90))   # (elevation, azimuth) in degrees


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def contact_heatmap(path: Path | str, vertices: np.ndarray, frequency: np.ndarray, title: str,
                    dpi: int = 100) -> Path:
    """Object vertices (object frame) coloured by contact frequency, from three views."""
    plt = _pyplot()
    v = np.asarray(vertices, np.float64) * 100.0  # cm
    order = np.argsort(frequency)  # hot vertices drawn last (on top)
    fig = plt.figure(figsize=(12, 4.4), dpi=dpi)
    vmax = max(float(np.max(frequency)) if len(frequency) else 0.0, 1e-6)
    span = (v.max(0) - v.min(0)).max() / 2 if len(v) else 1.0
    mid = (v.max(0) + v.min(0)) / 2 if len(v) else np.zeros(3)
    sc = None
    for k, (elev, azim) in enumerate(VIEWS):
        ax = fig.add_subplot(1, len(VIEWS), k + 1, projection="3d")
        sc = ax.scatter(v[order, 0], v[order, 1], v[order, 2], c=frequency[order], cmap="inferno",
                        vmin=0.0, vmax=vmax, s=4, linewidths=0)
        ax.view_init(elev=elev, azim=azim)
        for setter, m in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), mid, strict=True):
            setter(m - span, m + span)
        ax.set_box_aspect((1, 1, 1))
        ax.set_xlabel("x (cm)")
        ax.set_ylabel("y (cm)")
        ax.set_zlabel("z (cm)")
        ax.tick_params(labelsize=7)
    fig.suptitle(title)
    if sc is not None:
        fig.colorbar(sc, ax=fig.axes, shrink=0.7, label="share of frames in contact")
    fig.savefig(path)
    plt.close(fig)
    return Path(path)


def _panel(ax, curves: list[Curve], scale: float, ylabel: str, empty: str) -> None:
    for c in curves:
        ax.plot(np.arange(len(c.values)), scale * c.values, label=c.label, lw=1.5)
    if curves:
        ax.legend(fontsize=8, loc="upper left")
    else:
        ax.text(0.5, 0.5, empty, ha="center", va="center", transform=ax.transAxes, color="0.4")
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)


def error_plots(path: Path | str, curves: ErrorCurves, title: str, dpi: int = 100) -> Path:
    """Object position and rotation error of each executed trajectory, and hand penetration,
    over frames (three stacked panels)."""
    plt = _pyplot()
    fig, axes = plt.subplots(3, 1, figsize=(8, 7.5), dpi=dpi, sharex=True)
    _panel(axes[0], curves.position_m, 100.0, "object position error (cm)",
           "no executed trajectory with ground truth")
    _panel(axes[1], curves.rotation_rad, np.degrees(1.0), "object rotation error (deg)",
           "no executed trajectory with ground truth")
    ref = "true object" if curves.reference == "truth" else "estimated object (no ground truth)"
    _panel(axes[2], curves.penetration_m, 1000.0, "penetration (mm)", "nothing to measure")
    axes[2].set_title(f"penetration into the {ref}", fontsize=9)
    axes[2].set_xlabel("frame")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return Path(path)


def _held_spans(ax, held: np.ndarray | None, label: bool) -> None:
    """Shade the truly held frames (one band per run)."""
    if held is None or not np.any(held):
        return
    h = np.concatenate([[False], np.asarray(held, bool), [False]])
    starts, ends = np.flatnonzero(~h[:-1] & h[1:]), np.flatnonzero(h[:-1] & ~h[1:])
    for k, (a, b) in enumerate(zip(starts, ends, strict=True)):
        ax.axvspan(a - 0.5, b - 0.5, color="0.88", zorder=0, label="truly held" if label and k == 0 else None)


def physics_timeline(path: Path | str, timeline: PhysicsTimeline, title: str, dpi: int = 100) -> Path:
    """What happened in the simulator, per frame (three stacked panels): the object's rise against
    gravity (executions and truth, with the `lifted` line at half the true peak), the hand → object
    normal force of the first execution in total and per fingertip, and every execution's
    hand–object contact count; the truly held frames shaded. A grasp that never loads, loads the
    wrong link or starts too early is visible at a glance."""
    plt = _pyplot()
    fig, axes = plt.subplots(3, 1, figsize=(8, 7.5), dpi=dpi, sharex=True)
    rise_ax, force_ax, count_ax = axes
    for k, ax in enumerate(axes):
        _held_spans(ax, timeline.held, label=k == 0)
    if timeline.true_rise is not None:
        peak = float(np.max(timeline.true_rise))
        rise_ax.plot(100.0 * timeline.true_rise, color="k", lw=2, label="truth")
        rise_ax.axhline(100.0 * LIFT_SHARE * peak, color="k", ls=":", lw=1, label="lifted above")
    for label, r in timeline.rise.items():
        rise_ax.plot(100.0 * r, lw=1.5, label=label)
    if not timeline.rise and timeline.true_rise is None:
        rise_ax.text(0.5, 0.5, "no gravity direction known", ha="center", va="center",
                     transform=rise_ax.transAxes, color="0.4")
    rise_ax.set_ylabel("object rise (cm)")
    if timeline.force:
        label, total = next(iter(timeline.force.items()))
        force_ax.plot(total, color="k", lw=1.5, ls="--", label=f"{label}: whole hand")
        tips = timeline.tip_force[label]
        for k, finger in enumerate(timeline.fingers):
            if np.any(tips[:, k] > 0):
                force_ax.plot(tips[:, k], lw=1.2, label=f"{finger} tip")
        force_ax.set_title(f"hand → object normal force ({label})", fontsize=9)
    else:
        force_ax.text(0.5, 0.5, "no execution", ha="center", va="center", transform=force_ax.transAxes,
                      color="0.4")
    force_ax.set_ylabel("force (N)")
    for label, n in timeline.contacts.items():
        count_ax.step(np.arange(len(n)), n, where="mid", lw=1.2, label=label)
    count_ax.set_ylabel("hand–object contacts")
    count_ax.set_xlabel("frame")
    for ax in axes:
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8, loc="upper left")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return Path(path)


def arm_tracking_plot(path: Path | str, fps: float, ik: dict | None, executed: dict | None, title: str,
                      dpi: int = 100) -> Path:
    """The arm's hand-base tracking error over time (issue 25): the IK's (target vs the solved
    angles' FK; `ik`: `pos_err_mm`, `rot_err_deg`, `ok` per frame, the arm_ik table) and the
    simulated arm's (target vs measured; `executed`: `base_pos_err_mm`, `base_rot_err_deg`),
    the IK's tolerances dashed, frames the IK judged not ok shaded. None: said on the plot."""
    plt = _pyplot()
    fig, axes = plt.subplots(2, 1, figsize=(8, 5), dpi=dpi, sharex=True)
    panels = (("pos_err_mm", "base_pos_err_mm", "position error (mm)", 10.0),
              ("rot_err_deg", "base_rot_err_deg", "rotation error (deg)", 5.0))
    for ax, (ik_key, sim_key, ylabel, tol) in zip(axes, panels, strict=True):
        drawn = False
        if ik is not None:
            t = np.arange(len(ik[ik_key])) / fps
            ax.plot(t, ik[ik_key], label="IK (solved angles)", color="tab:blue")
            bad = ~np.asarray(ik["ok"], bool)
            for k in np.flatnonzero(bad):
                ax.axvspan(k / fps - 0.5 / fps, k / fps + 0.5 / fps, color="tab:red", alpha=0.15, lw=0)
            drawn = True
        if executed is not None:
            t = np.arange(len(executed[sim_key])) / fps
            ax.plot(t, executed[sim_key], label="simulated arm (measured)", color="tab:orange")
            drawn = True
        ax.axhline(tol, color="grey", ls="--", lw=0.8, label="IK tolerance")
        ax.set_ylabel(ylabel)
        if not drawn:
            ax.text(0.5, 0.5, "arm_ik not computed (c2dex run arm-ik)", ha="center", va="center",
                    transform=ax.transAxes)
        ax.legend(loc="upper right", fontsize=7)
    axes[-1].set_xlabel("time (s); shaded: frames the IK judged not ok")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return Path(path)
