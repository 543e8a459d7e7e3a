"""The main job on embedded defaults (``make demo``): the whole pipeline on the 3-1 DK.

datasets -> sweep (Hydra multirun, local launcher; results collected by the Hydra callback)
-> a short Optuna search in the same sweep (TPE, journal-file storage in the sweep folder)
-> scoring -> strategy synthesis -> strategy YAML -> held-out check -> report and workspace map.
Everything lands under ``results/demo/``; the strategy at ``results/demo/strategy.yaml``.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

from rich.console import Console

from solvers.robot import load_robot

from .plots import workspace_map
from .report import write_report
from .synthesize import SynthOptions, synthesize
from .tables import write_table
from .workspace import grid_poses, solve_workspace

__all__ = ["run_demo"]


def _sweep(root: Path, experiment: str) -> None:
    cmd = [sys.executable, "-m", "sweep.cli", "sweep", "-m", f"experiment={experiment}", f"results_root={root}"]
    subprocess.run(cmd, check=True)


def run_demo(out: Path, heldout_size: int = 2000) -> None:
    """Run the pipeline into ``out`` (its name is the sweep name, ``demo``)."""
    console = Console()
    out = Path(out)
    t0 = time.perf_counter()
    console.rule("[bold]cdpr-sweep demo: 3-1 DK, NN guesses + Newton")
    console.print("1/5 sweep: 12 MLPs in 4 bundle jobs (batched training), basic launcher")
    _sweep(out.parent, "demo")
    console.print(f"2/5 Optuna (conf/experiment/demo_optuna.yaml): TPE trials over per-layer activations, "
                  f"journal storage {out / 'optuna.journal'}")
    _sweep(out.parent, "demo_optuna")
    console.print("3/5 synthesis: greedy min-sum set cover over S_r, the NNs and their mixtures")
    res = synthesize(out, SynthOptions(heldout_size=heldout_size))
    console.print("4/5 workspace key indicators of the 3-1 robot (exact IK, certified)")
    robot = load_robot("cdpr31")
    frame = solve_workspace(robot, grid_poses(robot, (-4.0, -10.0, -20.0), 41), M=10.0)
    write_table(frame, out / "workspace_ik31.csv")
    workspace_map(robot, frame, "T_max", out / "workspace_ik31_Tmax.png", label="max cable tension (N), M = 10 kg")
    console.print("5/5 report")
    report = write_report(out)
    h = res.heldout
    console.rule("[bold]result")
    console.print(f"strategy ({len(res.strategy.order)} guesses): " + " -> ".join(g.name for g in res.strategy.order))
    console.print(f"held-out check on {h['rows']} fresh DK problems, without the fallback: "
                  f"[bold]{h['failures']} failures[/bold], mean Newton calls {h['mean_newton_calls']:.3f} "
                  f"(max {h['max_newton_calls']}), mean iterations {h['mean_iterations']:.2f}, "
                  f"{h['time_us_per_solve']:.0f} us per solve")
    if h["failures"]:
        console.print(f"the robust fallback solves {h.get('fallback_solved', 0)} of those {h['failures']}")
    console.print(f"(Newton from S_r alone converges on {h['sr_success']:.1%} of them)")
    for what, path in (("results table", out / "results.parquet"), ("strategy", res.path),
                       ("synthesis log (MCAP)", out / "synth.mcap"), ("report", report),
                       ("workspace map", out / "workspace_ik31_Tmax.png"), ("jobs (weights, MCAP curves)", out / "jobs")):
        console.print(f"  {what:<28} {path}")
    console.print(f"done in {time.perf_counter() - t0:.0f} s")
