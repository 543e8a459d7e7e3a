"""The ``cdpr`` command. Heavy imports (torch, hydra) happen inside the subcommands that need them."""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np

__all__ = ["main"]


class UsageError(ValueError):
    """A user mistake reported as one line and exit code 2."""


def _parse_sets(items: list[str]) -> dict[str, dict[str, str]]:
    """``["newton.max_iter=20", ...]`` -> ``{"newton": {"max_iter": "20"}}``."""
    out: dict[str, dict[str, str]] = {}
    for item in items:
        key, sep, value = item.partition("=")
        group, dot, field = key.partition(".")
        if not sep or not dot:
            raise UsageError(f"--set expects GROUP.KEY=VALUE (e.g. newton.max_iter=20), got {item!r}")
        out.setdefault(group, {})[field] = value
    return out


def _apply(obj, values: dict[str, str], group: str):
    """A copy of dataclass ``obj`` with string ``values`` converted to the fields' types."""
    fields = {f.name: f for f in dataclasses.fields(obj)}
    changes = {}
    for key, value in values.items():
        if key not in fields:
            raise UsageError(f"--set {group}.{key}: unknown key; valid: {', '.join(sorted(fields))}")
        kind = type(getattr(obj, key))
        if value.lower() in ("none", "null") and "None" in str(fields[key].type):
            changes[key] = None
            continue
        try:
            changes[key] = value.lower() in ("1", "true", "yes") if kind is bool else kind(value)
        except ValueError:
            raise UsageError(f"--set {group}.{key}={value}: not a {kind.__name__}") from None
    try:
        return dataclasses.replace(obj, **changes)
    except ValueError as exc:
        raise UsageError(str(exc)) from None


def _cmd_solve(args) -> int:
    from solvers.continuation import ContinuationOptions
    from solvers.problem import input_names, solution_names
    from solvers.robot import load_robot
    from solvers.strategy import Strategy

    from .tables import read_table, write_table

    sets = _parse_sets(args.set)
    unknown_groups = set(sets) - {"newton", "continuation"}
    if unknown_groups:
        raise UsageError(f"--set: unknown group(s) {sorted(unknown_groups)}; valid: newton, continuation")
    if args.strategy:
        strategy = Strategy.load(args.strategy)
        if strategy.problem != args.problem or strategy.robot != args.robot:
            raise UsageError(f"{args.strategy} solves {strategy.problem} of {strategy.robot}, "
                             f"not {args.problem} of {args.robot}")
        robot = strategy.make_robot()
    else:
        robot = load_robot(args.robot, args.cable, d=args.d)
        strategy = Strategy(problem=args.problem, robot=robot.name, cable=robot.cable.name, d=args.d)
    strategy.newton = _apply(strategy.newton, sets.get("newton", {}), "newton")
    continuation = _apply(ContinuationOptions(), sets.get("continuation", {}), "continuation")
    df = read_table(args.inp)
    need = input_names(robot, args.problem)
    missing = [c for c in need if c not in df.columns]
    if missing:
        raise UsageError(f"{args.inp}: missing column(s) {missing}; {args.problem} of {robot.name} needs {need}")
    known = set(solution_names(robot)) | {"status", "message", "newton_calls", "iterations", "guess",
                                          "certified", "time_us", "residual"}
    unknown = [c for c in df.columns if c not in known]
    if unknown:
        raise UsageError(f"{args.inp}: unknown column(s) {unknown}; {args.problem} of {robot.name} reads {need}")
    try:
        X = df[need].to_numpy(dtype=float)
    except (TypeError, ValueError) as exc:
        raise UsageError(f"{args.inp}: non-numeric values in {need}: {exc}") from None
    t0 = time.perf_counter()
    result = strategy.solve(X, robot=robot, fallback=args.fallback == "robust",
                            certify=not args.no_certify, continuation=continuation)
    elapsed = time.perf_counter() - t0
    write_table(result.to_frame(), args.out)
    counts = {s: int(np.sum(result.status == s)) for s in ("ok", "failed", "invalid")}
    print(f"{len(X)} rows in {elapsed:.3f} s: {counts['ok']} ok ({int(result.certified.sum())} certified), "
          f"{counts['failed']} failed, {counts['invalid']} invalid -> {args.out}", file=sys.stderr)
    return 0


def _cmd_mass_limit(args) -> int:
    from solvers.mass_limit import mass_at_pose, workspace_mass_limit
    from solvers.robot import load_robot

    robot = load_robot("cdpr21", args.cable, d=args.d)
    if args.xmin is not None:
        M_l, x, z = workspace_mass_limit(robot, args.xmin)
        out = {"M_l": M_l, "x": x, "z": z, "d": args.d, "xmin": args.xmin}
    else:
        if args.x is None or args.z is None:
            raise UsageError("mass-limit needs --x and --z (one pose) or --xmin (the workspace limit)")
        res = mass_at_pose(robot, [[args.x, args.z]])
        if not res.converged[0]:
            raise UsageError(f"no mass limit found at ({args.x}, {args.z}): Newton on S_M did not converge")
        out = {"M": float(res.M[0]), "x": args.x, "z": args.z, "d": args.d,
               "sagging_cable": int(res.sagging[0]) + 1}
    print(json.dumps(out) if args.json else "\n".join(f"{k} = {v}" for k, v in out.items()))
    return 0


def _cmd_synth(args) -> int:
    from .synthesize import SynthOptions, install, synthesize

    run_dir = Path(args.run_dir)
    if not (run_dir / "jobs").is_dir():
        raise UsageError(f"{run_dir}: not a sweep folder (no jobs/); run `cdpr sweep -m ...` first")
    opts = SynthOptions(heldout_size=args.heldout_size, top_k=args.top_k, cost=args.cost,
                        max_length=args.max_length, blocks=tuple(args.blocks) if args.blocks else None,
                        synth_size=args.synth_size)
    res = synthesize(run_dir, opts)
    h = res.heldout
    print(f"strategy: {' -> '.join(g.name for g in res.strategy.order)}")
    print(f"synthesis set: {h['synthesis_rows']} rows, {h['synthesis_failures']} failures, "
          f"{res.candidates} candidates ({res.evaluations} lazy sample evaluations)")
    print(f"held-out ({h['rows']} rows, no fallback): {h['failures']} failures, mean Newton calls "
          f"{h['mean_newton_calls']:.3f} (max {h['max_newton_calls']}), mean iterations {h['mean_iterations']:.2f}, "
          f"{h['time_us_per_solve']:.1f} us per solve")
    if h["failures"]:
        print(f"the robust fallback solves {h.get('fallback_solved', 0)} of the {h['failures']} held-out failures")
    print(f"wrote {res.path} and {run_dir / 'synth.mcap'}")
    if args.install:
        print(f"installed {install(res.path, args.install)}")
    return 0


def _cmd_results(args) -> int:
    from .results import format_table, load, load_optuna, query

    if args.optuna:
        if len(args.run_dirs) != 1:
            raise UsageError("--optuna reads the study of one sweep folder")
        table = load_optuna(args.run_dirs[0], storage=args.storage)
    else:
        table = load(*args.run_dirs)
    try:
        sort = args.sort.split(",") if args.sort else None
        out = query(table, where=args.where, sort=sort, top=args.top, group_by=args.group_by)
    except (SyntaxError, NameError, KeyError, TypeError) as exc:
        raise UsageError(f"--where {args.where!r}: {exc}") from None
    print(format_table(out, args.format, args.cols))
    return 0


def _cmd_report(args) -> int:
    from .report import write_report

    print(f"wrote {write_report(args.run_dir, args.out)}")
    return 0


def _cmd_workspace(args) -> int:
    from solvers.robot import load_robot
    from solvers.strategy import Strategy

    from .plots import workspace_map
    from .tables import write_table
    from .workspace import grid_poses, solve_workspace, workspace_mass_limits

    robot = load_robot(args.robot, args.cable, d=args.d)
    strategy = Strategy.load(args.strategy) if args.strategy else None
    if strategy is not None and (strategy.problem != "ik" or strategy.robot != robot.name):
        raise UsageError(f"{args.strategy} is a {strategy.problem} strategy of {strategy.robot}; "
                         f"the workspace needs an ik strategy of {robot.name}")
    d = robot.anchors[1, 0] if robot.planar else None
    z = args.z or ([-1.0, -0.5 * d] if robot.planar else [-4.0, -10.0, -20.0])  # paper V.A.2 workspace for 2-1
    poses = grid_poses(robot, z, args.n) if not robot.planar else grid_poses(robot, np.linspace(min(z), max(z), args.n), args.n)
    out = Path(args.out)
    t0 = time.perf_counter()
    frame = solve_workspace(robot, poses, args.M, strategy)
    if robot.planar:
        frame = workspace_mass_limits(robot, frame)
    elapsed = time.perf_counter() - t0
    stem = f"workspace_{robot.name}_M{args.M:g}"
    write_table(frame, out / f"{stem}.csv")
    maps = [("T_max", "max cable tension (N)"), ("tension_ratio", "tension ratio max/min"),
            ("clearance", "lowest cable point below B (m)"), ("newton_calls", "Newton calls")]
    if robot.planar:
        maps.append(("M_limit", "mass limit at the pose (kg)"))
    for col, label in maps:
        workspace_map(robot, frame, col, out / f"{stem}_{col}.png", label=label)
    ok = frame["status"] == "ok"
    top = frame.loc[frame["T_max"].idxmax()]
    where = ", ".join(f"{n} = {top[n]:.3f}" for n in robot.pose_names)
    print(f"{len(frame)} poses in {elapsed:.2f} s: {int(ok.sum())} ok, {int((~ok).sum())} not; "
          f"max tension {top['T_max']:.1f} N (cable {int(top['T_max_cable'])}) at {where}; "
          f"max tension ratio {frame['tension_ratio'].max():.3g}; max clearance {frame['clearance'].max():.3g} m; "
          f"mean Newton calls {frame['newton_calls'].mean():.3f}")
    if robot.planar:
        print(f"mass limit over the grid: {frame['M_limit'].max():.4g} kg")
    print(f"wrote {out / stem}.csv and {len(maps)} maps")
    return 0


def _cmd_mcap(args) -> int:
    from .mcaplog import format_summary, summary

    path = Path(args.file)
    if not path.is_file():
        raise UsageError(f"{path}: no such file")
    print(format_summary(summary(path)))
    return 0


def _cmd_demo(args) -> int:
    from .demo import run_demo

    run_demo(Path(args.out))
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="cdpr", description="Exact kinematics of sagging-cable CDPRs and NN sweeps")
    sub = p.add_subparsers(dest="command", required=True)

    s = sub.add_parser("solve", help="solve a table of IK or DK problems")
    s.add_argument("problem", choices=["ik", "dk"])
    s.add_argument("--robot", required=True, help="cdpr21 | cdpr31 (conf/robot/)")
    s.add_argument("--in", dest="inp", required=True, help="input table (.csv or .parquet)")
    s.add_argument("--out", required=True, help="output table (.csv or .parquet)")
    s.add_argument("--cable", default="dyneema4", help="conf/cable/ name (default dyneema4)")
    s.add_argument("--d", type=float, default=None, help="2-1 winch distance (m)")
    s.add_argument("--strategy", default=None, help="strategy YAML (default: S_r then the robust solver)")
    s.add_argument("--fallback", choices=["robust", "none"], default="robust")
    s.add_argument("--no-certify", action="store_true", help="skip the Krawczyk certificate")
    s.add_argument("--set", action="append", default=[], metavar="GROUP.KEY=VALUE",
                   help="override newton.{max_iter,tol,eps,admissible,interior} (interior=null: "
                        "the paper's plain Newton) or continuation.*")
    s.set_defaults(func=_cmd_solve)

    m = sub.add_parser("mass-limit", help="2-1 mass limit at a pose or over the workspace")
    m.add_argument("--d", type=float, default=10.0)
    m.add_argument("--x", type=float)
    m.add_argument("--z", type=float)
    m.add_argument("--xmin", type=float, default=None)
    m.add_argument("--cable", default="dyneema4")
    m.add_argument("--json", action="store_true")
    m.set_defaults(func=_cmd_mass_limit)

    sub.add_parser("sweep", help="run a Hydra sweep: cdpr sweep -m experiment=NAME [hydra overrides]")

    y = sub.add_parser("synth", help="synthesize a strategy from a finished sweep")
    y.add_argument("run_dir", help="results/<sweep>")
    y.add_argument("--heldout-size", type=int, default=2000)
    y.add_argument("--synth-size", type=int, default=None, help="use only the first N synthesis rows")
    y.add_argument("--top-k", type=int, default=9, help="models that take part in mixtures")
    y.add_argument("--cost", choices=["iterations", "calls", "time"], default="iterations")
    y.add_argument("--max-length", type=int, default=16)
    y.add_argument("--blocks", nargs="+", default=None, help="mixed blocks: pose L0 Fx Fz forces Fz_2 ...")
    y.add_argument("--install", metavar="NAME", default=None, help="also write conf/strategy/NAME.yaml")
    y.set_defaults(func=_cmd_synth)

    r = sub.add_parser("results", help="query results tables of sweeps")
    r.add_argument("run_dirs", nargs="*", default=["results/*"], help="sweep folders or globs (default results/*)")
    r.add_argument("--where", default=None, help="pandas expression, e.g. \"layers >= 3 and activation_1 == 'celu'\"")
    r.add_argument("--sort", default=None, help="comma-separated columns, -col for descending")
    r.add_argument("--top", type=int, default=None)
    r.add_argument("--cols", nargs="+", default=None)
    r.add_argument("--group-by", nargs="+", default=None)
    r.add_argument("--format", choices=["table", "csv", "json", "markdown"], default="table")
    r.add_argument("--optuna", action="store_true", help="the sweep's Optuna trials joined with its results")
    r.add_argument("--storage", default=None, help="Optuna storage (default journal:RUN_DIR/optuna.journal)")
    r.set_defaults(func=_cmd_results)

    rp = sub.add_parser("report", help="markdown summary and PNG plots of a sweep")
    rp.add_argument("run_dir")
    rp.add_argument("--out", default=None, help="folder (default RUN_DIR/report)")
    rp.set_defaults(func=_cmd_report)

    ws = sub.add_parser("workspace", help="workspace key indicators: exact IK over a grid, CSV and maps")
    ws.add_argument("--robot", default="cdpr31")
    ws.add_argument("--cable", default="dyneema4")
    ws.add_argument("--d", type=float, default=None)
    ws.add_argument("--M", type=float, default=10.0, help="load mass (kg)")
    ws.add_argument("--z", type=float, nargs="+", default=None, help="z-slices (3-1) or z range ends (2-1)")
    ws.add_argument("--n", type=int, default=41, help="grid points per axis")
    ws.add_argument("--strategy", default=None, help="an ik strategy YAML (default S_r + robust)")
    ws.add_argument("--out", default="results/workspace")
    ws.set_defaults(func=_cmd_workspace)

    mc = sub.add_parser("mcap", help="MCAP logs")
    mc_sub = mc.add_subparsers(dest="mcap_command", required=True)
    ms = mc_sub.add_parser("summary", help="topics, message counts and time range of a file")
    ms.add_argument("file")
    ms.set_defaults(func=_cmd_mcap)

    d = sub.add_parser("demo", help="the main job on embedded defaults")
    d.add_argument("--out", default="results/demo")
    d.set_defaults(func=_cmd_demo)
    return p


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["sweep"]:  # everything after it belongs to Hydra (-m, overrides, --help)
        from .launch import launch

        return launch(argv[1:])
    argv = [f"--sort={argv[i + 1]}" if a == "--sort" and i + 1 < len(argv) else a
            for i, a in enumerate(argv) if not (i > 0 and argv[i - 1] == "--sort")]  # --sort -col
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except ValueError as exc:  # UsageError, TableError, unknown robot/cable names of the loaders
        print(f"cdpr: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
