"""`c2dex`: run, status, explain, show, gc, export (and the dataset tools)."""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
from collections.abc import Sequence

from .flow.config import find_pipeline, load_pipeline
from .flow.errors import PipelineError
from .flow.logs import said_once
from .runtime import log_to_stderr
from .synth.config import DEFAULT_GENERATOR, GENERATORS


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number ≥ 1, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number ≥ 1, got {value}")
    return value


def _seq_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--seq", "-s", nargs="+", action="extend", default=[], metavar="S",
                   help="only these sequences (several after one --seq, or --seq repeated)")


def _common(p: argparse.ArgumentParser, variants: bool = True) -> None:
    p.add_argument("--pipeline", help="path to pipeline.yaml (default: nearest, or $C2DEX_PIPELINE)")
    p.add_argument("--dataset", "-d", help="dataset name from pipeline.yaml")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a parameter or datasets.<name>.<option> (repeatable)")
    if variants:
        p.add_argument("--variant", "-v", dest="variants", action="append", default=[],
                       help="variant(s) to use (repeatable; default from pipeline.yaml)")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="c2dex", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    run = sub.add_parser("run", help="compute what is missing or stale")
    run.add_argument("names", nargs="*", help="targets or tasks (default: all tasks)")
    _common(run)
    _seq_option(run)
    run.add_argument("-j", "--jobs", type=_positive_int, default=None,
                     help="worker processes (default: cores)")
    run.add_argument("--executor", choices=["inline", "local", "ray"], default="local")
    run.add_argument("--ray-address", default=None, help="address of a running Ray cluster")
    run.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                     help="one line per task (done/total, ETA); default: redrawn on a terminal, "
                     "plain lines every 30 s otherwise; --progress also prints them at the end")
    run.add_argument("--traceback", action="store_true", help="print failures' tracebacks")

    status = sub.add_parser("status", help="per task: done, stale, missing (and why)")
    status.add_argument("names", nargs="*")
    _common(status)
    _seq_option(status)
    status.add_argument("--json", action="store_true", help="one JSON record per node")

    explain = sub.add_parser("explain", help="the key parts of a node and what changed")
    explain.add_argument("task")
    _common(explain)
    explain.add_argument("--seq", "-s", default=None)

    show = sub.add_parser("show", help="artifact path, manifest, schema and first rows")
    show.add_argument("task")
    _common(show)
    show.add_argument("--seq", "-s", default=None)
    show.add_argument("--rows", type=int, default=5)

    verify = sub.add_parser("verify", help="sha256-check every cached artifact, remove the damaged "
                                           "ones and recompute what the named targets need")
    verify.add_argument("names", nargs="*", help="targets or tasks to recompute (default: the defaults)")
    _common(verify)
    _seq_option(verify)
    verify.add_argument("-j", "--jobs", type=_positive_int, default=None)
    verify.add_argument("--no-run", action="store_true", help="only check and remove, do not recompute")

    report = sub.add_parser("report", help="sequence reports (overlay video, contact heat map, error "
                                           "curves, rerun recording) and results/<dataset>/index.html")
    _common(report)
    _seq_option(report)
    report.add_argument("-j", "--jobs", type=_positive_int, default=None,
                        help="worker processes (default: cores)")
    report.add_argument("--executor", choices=["inline", "local", "ray"], default="local")
    report.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                        help="one line per task (as for run)")
    report.add_argument("--traceback", action="store_true", help="print failures' tracebacks")
    report.add_argument("--no-index", action="store_true", help="do not (re)write index.html")

    gc = sub.add_parser("gc", help="delete artifacts the pipeline no longer reaches")
    _common(gc, variants=False)
    gc.add_argument("--keep", type=int, default=50, help="also keep the N newest others")
    gc.add_argument("--dry-run", action="store_true")
    export = sub.add_parser("export", help="an executed or retargeted trajectory as a ROS 2 bag, CSV "
                            "or NPZ (docs/export.md)")
    export.add_argument("--seq", "-s", required=True, help="the sequence")
    _common(export)
    export.add_argument("--stage", choices=["executed", "commanded", "retargeted"], default="executed",
                        help="executed: the simulated residual-RL result (rl_refine, default); "
                        "commanded: the open-loop servo and wrist targets, grip included (replay); "
                        "retargeted: the retargeting optimiser's output (retarget_solve)")
    export.add_argument("--format", choices=["rosbag2", "csv", "npz"], default="rosbag2")
    export.add_argument("--storage", choices=["sqlite3", "mcap"], default="sqlite3",
                        help="rosbag2 storage plugin")
    export.add_argument("--out", required=True, help="output path (a bag folder, or a .csv/.npz file)")
    export.add_argument("--force", action="store_true", help="replace an existing output (and, with "
                        "--robot, export an arm trajectory that is not executable)")
    export.add_argument("--robot", choices=["g1"], default=None,
                        help="add the arm carrying the hand (arm_ik's joints on <namespace>/g1/joint_states; "
                        "refused where arm_ik found it not executable, unless --force)")
    export.add_argument("--side", choices=["right", "left"], default=None,
                        help="the hand (default: the trajectory's; it must agree)")
    export.add_argument("--mount", default="none", metavar="none|g1|'X Y Z R P Y'",
                        help="wrist mounting offset, arm wrist link → hand base: none (the hand base "
                        "pose), g1 (right Inspire on the G1, hands.md §1.2) or six numbers (m, rad)")
    export.add_argument("--world-frame", default="world", help="frame_id of the poses (the "
                        "sequence's camera frame)")
    export.add_argument("--wrist-frame", default=None, help="name of what the wrist pose locates")
    export.add_argument("--namespace", default="/c2dex", help="topic prefix")
    export.add_argument("--start-time", default="0", metavar="SECONDS",
                        help="time stamp of frame 0 (s, decimal; default 0)")
    export.add_argument("--joint-prefix", default="", help="prepended to joint names (Unitree: R_ or L_)")
    export.add_argument("--hardware", choices=["auto", "on", "off"], default="auto",
                        help="the Inspire [0, 1] command topic (auto: when the hand is an Inspire)")
    synth = sub.add_parser("synth", help="generate a SynthHOI set in the upstream tools' formats")
    synth.add_argument("--out", required=True, help="output folder (one sub-folder per sequence)")
    synth.add_argument("--n", type=int, default=4, help="number of sequences")
    synth.add_argument("--seed", type=int, default=0)
    synth.add_argument("--difficulty", choices=["easy", "medium", "hard"], default="medium")
    synth.add_argument("--objects", nargs="*", default=[], help="catalogue names (default: all)")
    synth.add_argument("--min-frames", type=int, default=60)
    synth.add_argument("--max-frames", type=int, default=150)
    synth.add_argument("--generator", choices=GENERATORS, default=DEFAULT_GENERATOR,
                       help="generator version (docs/synthetic.md); synthhoi-v1/v2: the earlier benchmarks")
    synth.add_argument("--no-contact", action="store_true",
                       help="the hand comes to a few cm of the object and retreats, never touching it")
    convert = sub.add_parser("convert", help="a public capture layout → the HOI-trajectory folder of "
                             "`--dataset hoi` (docs/own-data.md)")
    convert.add_argument("--from", dest="fmt", required=True,
                         choices=["grab", "arctic", "geneoh-taco", "t800-grab"])
    convert.add_argument("src", help="the source sequence file")
    convert.add_argument("--out", required=True, help="the sequence folder to write")
    convert.add_argument("--mesh", default=None, help="the object mesh (default: where the format keeps it)")
    convert.add_argument("--fps", type=float, default=None, help="keep every k-th frame for about this rate")
    convert.add_argument("--side", choices=["right", "left"], default="right", help="the hand (ARCTIC, GRAB)")
    convert.add_argument("--gravity", type=float, nargs=3, default=None, metavar=("X", "Y", "Z"),
                         help="gravity in the source's world frame (default: the format's, if known)")
    convert.add_argument("--force", action="store_true", help="replace an existing output folder")
    return parser


def cmd_convert(args) -> int:
    from pathlib import Path

    from .io.convert import ConvertOptions, convert
    from .io.errors import FormatError

    try:
        options = ConvertOptions(mesh=Path(args.mesh) if args.mesh else None, fps=args.fps, side=args.side,
                                 gravity=tuple(args.gravity) if args.gravity else None, force=args.force)
        capture = convert(args.fmt, Path(args.src), Path(args.out), options)
    except (FormatError, ValueError, FileExistsError) as exc:
        raise PipelineError(str(exc).splitlines()[0]) from None
    print(f"{args.out}: {capture.n_frames} frames at {capture.fps:g} fps, {capture.side} hand as "
          f"{capture.hand_kind}, object {capture.object_name}, gravity "
          f"{'unknown (pass --gravity)' if capture.gravity is None else capture.gravity.round(3).tolist()}")
    return 0


def cmd_synth(args) -> int:
    from .synth.config import SynthConfig
    from .synth.generate import generate_dataset

    try:
        cfg = SynthConfig(n=args.n, seed=args.seed, difficulty=args.difficulty, objects=tuple(args.objects),
                          min_frames=args.min_frames, max_frames=args.max_frames, generator=args.generator,
                          no_contact=args.no_contact)
    except ValueError as exc:
        raise PipelineError(f"c2dex synth: {exc}") from None
    for s in generate_dataset(args.out, cfg):
        print(f"{s.name}: {s.object}, {s.n_frames} frames, grasp after {s.grasp_attempts} attempt(s), "
              f"max penetration {s.max_penetration_mm:.2f} mm, contact in {s.contact_frames} frames")
    return 0


def _session(args):
    from .flow.planner import Session

    path = args.pipeline or find_pipeline()
    return Session(load_pipeline(path, args.overrides))


def _variants(session, args) -> list[str]:
    """`--variant`s, else the named targets' own variants (pipeline.yaml), else the defaults."""
    names = getattr(args, "names", None)
    if names is None:
        names = [args.task] if getattr(args, "task", None) else []
    return list(dict.fromkeys(args.variants)) or list(session.pipeline.variants_for(names))


def _node(session, args):
    from .flow.planner import Node

    spec = session.pipeline.tasks.get(args.task)
    if spec is None:
        raise PipelineError(f"{session.pipeline.path}: unknown task '{args.task}'")
    dataset = session.pipeline.dataset(args.dataset).name
    variants = _variants(session, args)
    if spec.scope == "sequence" and not args.seq:
        raise PipelineError(f"task '{args.task}' runs per sequence: pass --seq")
    if spec.scope == "sequence" and args.seq not in session.sequences(dataset):
        raise PipelineError(f"dataset '{dataset}': unknown sequence '{args.seq}'")
    nodes = session.nodes([args.task], dataset, [args.seq] if args.seq else None, variants)
    if spec.scope == "report":
        target = Node(args.task, dataset, None, None, tuple(variants))
    else:
        target = Node(args.task, dataset, args.seq if spec.scope == "sequence" else None,
                      variants[0])
    return nodes, target


def cmd_run(args) -> int:
    from .flow.executors import make_executor
    from .flow.runner import run_nodes

    session = _session(args)
    dataset = session.pipeline.dataset(args.dataset).name
    nodes = session.nodes(args.names, dataset, args.seq, _variants(session, args))
    if args.executor == "inline" and args.jobs not in (None, 1):
        raise PipelineError("--executor inline runs one task at a time: drop -j")
    report = run_nodes(session, nodes, lambda: make_executor(args.executor, args.jobs,
                                                             args.ray_address), args.progress)
    print(report.summary())
    if report.failures:
        print(f"{len(report.failures)} failed:")
        for o in report.failures:
            where = o.node.seq if o.node.seq is not None else "(all)"
            print(f"  {o.node.task:<18} {where:<20} {o.node.ref_variant:<10} {o.error}")
            if args.traceback and o.traceback:
                print(o.traceback)
    return 0 if report.ok else 1


REPORT_TASK = "report"


def cmd_report(args) -> int:
    """`c2dex run report` (restricted by --seq), the report folders, then index.html over every
    sequence report on disk (docs/report.md)."""
    from .report.html import load_entry, write_index

    args.names, args.ray_address = [REPORT_TASK], None
    rc = cmd_run(args)
    session = _session(args)
    pipeline = session.pipeline
    dataset = pipeline.dataset(args.dataset).name
    spec = pipeline.tasks.get(REPORT_TASK)
    if spec is None or not spec.exports:
        raise PipelineError(f"{pipeline.path}: no '{REPORT_TASK}' task with exports")
    template = spec.exports[0][1]

    def folder(seq: str, variant: str):
        return pipeline.export_target(template, dataset=dataset, variant=variant, seq=seq,
                                      task=REPORT_TASK).parent

    for seq in args.seq or session.sequences(dataset):
        for variant in _variants(session, args):
            if folder(seq, variant).is_dir():
                print(folder(seq, variant))
    if not args.no_index:
        entries = [load_entry(seq, v, folder(seq, v)) for seq in session.sequences(dataset)
                   for v in pipeline.variants if folder(seq, v).is_dir()]
        print(write_index(pipeline.results_dir / dataset, dataset, entries))
    session.close()
    return rc


def cmd_verify(args) -> int:
    from .flow.executors import make_executor
    from .flow.runner import run_nodes

    session = _session(args)
    store = session.store
    checked, damaged = 0, []
    for task, key, manifest in store.manifests():
        checked += 1
        problem = "unreadable manifest" if manifest is None else store.damage(task, key, manifest, deep=True)
        if problem is not None:
            damaged.append(f"{task}/{key}: {problem}")
            store.quarantine(task, key)
    print(f"verified {checked} artifacts (sha256): {len(damaged)} damaged, removed")
    for line in damaged:
        print(f"  {line}")
    if args.no_run:
        return 0
    dataset = session.pipeline.dataset(args.dataset).name
    nodes = session.nodes(args.names, dataset, args.seq, _variants(session, args))
    report = run_nodes(session, nodes, lambda: make_executor("local", args.jobs), False)
    print(report.summary())
    return 0 if report.ok else 1


def cmd_status(args) -> int:
    from .flow.inspect import StatusWalker, status_table

    session = _session(args)
    dataset = session.pipeline.dataset(args.dataset).name
    nodes = session.nodes(args.names, dataset, args.seq, _variants(session, args))
    statuses = StatusWalker(session).walk(nodes)
    session.close()
    if args.json:
        for s in statuses:
            record = {"task": s.node.task, "seq": s.node.seq, "variant": s.node.ref_variant,
                      "state": s.state, "reason": s.reason, "key": s.key}
            if s.if_computed:  # input → [computed, total]: read where computed, never computed
                record["if_computed"] = {name: list(found) for name, found in s.if_computed.items()}
            print(json.dumps(record))
    else:
        print(status_table(statuses))
    return 0


def cmd_explain(args) -> int:
    from .flow.inspect import StatusWalker, explain_text

    session = _session(args)
    nodes, target = _node(session, args)
    walker = StatusWalker(session)
    for node in nodes:
        status = walker.status(node)
        if node == target:
            print(explain_text(status))
            return 0
    raise PipelineError(f"no node {target}")


def cmd_show(args) -> int:
    from .flow.inspect import StatusWalker
    from .flow.tables import read_arrow

    session = _session(args)
    nodes, target = _node(session, args)
    walker = StatusWalker(session)
    status = None
    for node in nodes:
        st = walker.status(node)
        if node == target:
            status = st
    key = status.key if status.state == "done" else status.last_key
    if key is None:
        print(f"{target}: {status.state} ({status.reason}); nothing computed yet")
        return 1
    folder = session.store.artifact_dir(target.task, key)
    note = "" if status.state == "done" else f"  [{status.state}: showing the last run]"
    print(f"{target}\n  path: {folder}{note}")
    manifest = session.store.read_manifest(target.task, key) or {}
    brief = {k: manifest.get(k) for k in ("key", "digest", "timings", "host", "info")}
    brief["params"] = manifest.get("parts", {}).get("params")
    print("  manifest: " + json.dumps(brief, default=str, indent=1).replace("\n", "\n  "))
    for name in sorted(manifest.get("files", {})):
        print(f"  file {name} ({manifest['files'][name]['size']} bytes)")
        if name.endswith(".parquet"):
            table = read_arrow(folder / name)
            for field in table.schema:
                print(f"    {field.name}: {field.type}")
            for row in table.slice(0, args.rows).to_pylist():
                shown = {k: (f"<{len(v)} values>" if isinstance(v, list) and len(v) > 6 else v)
                         for k, v in row.items()}
                print(f"    {shown}")
    return 0


def cmd_gc(args) -> int:
    from .flow.gc import collect

    session = _session(args)
    report = collect(session, args.keep, args.dry_run)
    verb = "would remove" if args.dry_run else "removed"
    print(f"kept {report.kept_current} current + {report.kept_recent} recent artifacts; "
          f"{verb} {len(report.removed)} ({report.bytes_freed / 1e6:.1f} MB), "
          f"{report.tmp_removed} leftover temporary folders")
    return 0


def _done_artifacts(session, dataset: str, seq: str, variant: str, tasks: Sequence[str]) -> dict:
    """task → the `Artifact` of (task, dataset, seq, variant) when it is computed and current;
    PipelineError (saying which `c2dex run` computes it) otherwise."""
    from .flow.context import Artifact
    from .flow.inspect import StatusWalker
    from .flow.planner import Node
    from .flow.store import UNAVAILABLE

    nodes = session.nodes(list(tasks), dataset, [seq], [variant])
    statuses = {s.node: s for s in StatusWalker(session).walk(nodes)}
    out = {}
    for task in tasks:
        st = statuses[Node(task, dataset, seq, variant)]
        where = f"{task} of {dataset}/{seq} (variant {variant})"
        if st.state != "done":
            why = f"{st.state} ({st.reason})" if st.reason else st.state
            raise PipelineError(f"{where} is {why}: compute it first with `c2dex run {task} "
                                f"--dataset {dataset} --seq {seq} --variant {variant}`")
        manifest = session.store.valid_manifest(task, st.key)
        if UNAVAILABLE in manifest:
            raise PipelineError(f"{where} is not available: {manifest[UNAVAILABLE]}")
        out[task] = Artifact(session.store.artifact_dir(task, st.key), manifest)
    return out


def _start_ns(text: str) -> int:
    from decimal import Decimal, InvalidOperation

    try:
        ns = Decimal(text) * 1_000_000_000
    except InvalidOperation:
        raise PipelineError(f"--start-time {text!r}: expected seconds, e.g. 0 or 1700000000.5") from None
    if not ns.is_finite() or ns < 0 or ns >= 2**63 or ns != ns.to_integral_value():  # int64 ns stamps
        raise PipelineError(f"--start-time {text!r}: expected finite non-negative seconds (below 2^63 ns) "
                            "with at most 9 decimals")
    return int(ns)


def _mount(text: str):
    parts = text.replace(",", " ").split()
    if len(parts) == 1:
        return parts[0]
    try:
        return tuple(float(p) for p in parts)
    except ValueError:
        raise PipelineError(f"--mount {text!r}: expected none, g1 or six numbers "
                            "'x y z roll pitch yaw'") from None


def cmd_export(args) -> int:
    session = _session(args)
    dataset = session.pipeline.dataset(args.dataset).name
    variants = _variants(session, args)
    if len(variants) != 1:
        raise PipelineError(f"export writes one trajectory: pass one --variant (got {', '.join(variants)})")
    if args.seq not in session.sequences(dataset):
        raise PipelineError(f"dataset '{dataset}': unknown sequence '{args.seq}'")
    tasks = {"executed": ["rl_refine", "retarget_solve"], "commanded": ["replay", "retarget_solve"],
             "retargeted": ["retarget_solve", "hoi_solve"]}[args.stage]
    if args.robot:
        tasks = [*tasks, "arm_ik"]
    arts = _done_artifacts(session, dataset, args.seq, variants[0], tasks)
    session.close()
    options = dict(format=args.format, storage=args.storage, side=args.side, world_frame=args.world_frame,
                   mount=_mount(args.mount), wrist_frame=args.wrist_frame, namespace=args.namespace,
                   start_ns=_start_ns(args.start_time), joint_prefix=args.joint_prefix,
                   hardware=args.hardware, force=args.force)
    info = {"dataset": dataset, "seq": args.seq, "variant": variants[0]}
    print(_export(args.stage, arts, args.out, options, info, robot=args.robot))
    return 0


def _export(stage: str, arts: dict, out: str, options: dict, info: dict, robot: str | None = None) -> str:
    """Read the stage's artifacts and write the export (library calls only); `robot`: add the
    arm joint trajectory of `arts["arm_ik"]` (refused where not executable, unless `force`)."""
    import torch

    from .export import (
        ExportError,
        ExportOptions,
        check_output,
        from_commanded,
        from_executed,
        from_retargeted,
        refuse_arm,
        refuse_failed,
        with_arm,
        write_export,
    )
    from .flow.errors import DamagedArtifact
    from .io.arm_traj import read_arm_traj
    from .io.errors import FormatError
    from .io.executed import read_commands, read_executed
    from .io.hoi import read_hoi
    from .io.robot_traj import read_robot_traj
    from .robot import load_robot_hand

    try:
        opts = ExportOptions(**options).check()   # the request's one check, before reading anything
        target = check_output(out, opts)
        traj = read_robot_traj(arts["retarget_solve"])
        arm = None
        if robot:   # before the stage's own reading: a refusal costs nothing
            arm_source = str(arts["arm_ik"].file("arm_q.parquet"))
            arm = read_arm_traj(arts["arm_ik"])
            refuse_arm(arm, opts.force, arm_source)
        if stage == "executed":
            source = str(arts["rl_refine"].file("executed.parquet"))
            ex = read_executed(arts["rl_refine"])
            refuse_failed(ex, source)           # before loading the hand
            hand = load_robot_hand(traj.hand, side=traj.side, dtype=torch.float64)
            data = from_executed(ex, hand, traj.fps, source)
        elif stage == "commanded":
            source = str(arts["replay"].file("commands.parquet"))
            hand = load_robot_hand(traj.hand, side=traj.side, dtype=torch.float64)
            data = from_commanded(read_commands(arts["replay"]), hand, traj.fps, source)
        else:
            source = str(arts["retarget_solve"].file("robot.parquet"))
            obj = read_hoi(arts["hoi_solve"]).object.poses
            data = from_retargeted(traj, obj, source)
        if arm is not None:
            data = with_arm(data, arm, opts.force, arm_source)
        return str(write_export(data, target, opts, info))
    except (ExportError, FormatError, DamagedArtifact) as exc:
        raise PipelineError(str(exc).splitlines()[0]) from None


RUNS = ("run", "report", "verify")  # commands that run tasks: a repeated log line is said once


COMMANDS = {"run": cmd_run, "status": cmd_status, "verify": cmd_verify, "explain": cmd_explain,
            "show": cmd_show, "gc": cmd_gc, "synth": cmd_synth, "report": cmd_report,
            "export": cmd_export, "convert": cmd_convert}


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    log_to_stderr()
    try:
        with said_once() if args.command in RUNS else contextlib.nullcontext():
            return COMMANDS[args.command](args)
    except (PipelineError, FileNotFoundError) as exc:
        print(f"c2dex: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("c2dex: interrupted", file=sys.stderr)
        return 130
    finally:
        sys.stdout.flush()


if __name__ == "__main__":
    sys.exit(main())
