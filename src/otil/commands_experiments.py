"""The experiment commands of ``otil``: ``rescore``, ``report``, ``sweep`` (with its ``--dry-run`` plan) and
``figure``; each handler takes the parsed flags and returns an exit code, as in `otil.commands`.
"""

from __future__ import annotations

import argparse
import os
from typing import Any

from otil.commands import UsageError, _agent_pairs, _seeds, _wandb_kwargs


def _rescore(args: argparse.Namespace) -> int:
    from otil.experiments import rescore as rs

    variants = [rs.parse_variant(v) for v in args.variant or []]
    res = rs.rescore(args.run, variants=variants, frames=args.frames, demos=args.demos, device=args.device,
                     progress=not args.no_progress)
    print(rs.markdown(res))
    if args.plot:
        print(f"wrote {rs.plot(res, args.plot)}")
    return 0


def _report(args: argparse.Namespace) -> int:
    from otil.experiments.report import report, report_sweep
    from otil.experiments.sweep import MANIFEST

    if args.sweep and args.runs:
        raise UsageError("give SWEEP_DIR or --runs, not both")
    if args.sweep:
        if not os.path.exists(os.path.join(args.sweep, MANIFEST)):
            raise FileNotFoundError(f"{args.sweep} is not a sweep directory (no {MANIFEST}); for run directories "
                                    "use otil report --runs DIR ...")
        res = report_sweep(args.sweep, args.out, partial=args.partial)
        print(res["markdown"])
        print(f"wrote {len(res['files'])} files under {res['out']}")
        return 0
    if not args.runs:
        raise UsageError("give SWEEP_DIR or --runs RUN_DIR ...")
    res = report(args.runs, args.out or "report", partial=args.partial, strict=args.strict)
    print(res["table"])
    dup = f", {len(res['duplicates'])} duplicates left out" if res["duplicates"] else ""
    print(f"\n{res['runs']} runs ({len(res['left_out'])} unfinished left out{dup}); wrote " + ", ".join(res["files"]))
    return 0


def _print_plan(res: dict[str, Any], out: str, *, estimate: bool, progress: bool) -> None:
    """``otil sweep --dry-run``: one line per cell (id, task, method, seed, frames, estimated time, demos)."""
    from otil.experiments.estimate import estimate_cells, format_duration, speed_key

    rows = res["cells"]
    rates = estimate_cells([r["params"] for r in rows], progress=progress) if estimate and rows else {}
    print(f"{'cell':18s} {'task':28s} {'method':16s} {'seed':>4s} {'frames':>9s} {'est. time':>11s}  demos")
    total = 0.0
    for r in rows:
        p = r["params"]
        sec = rates.get(speed_key(p), 0.0) * int(p["frames"])
        total += sec
        when = format_duration(sec) if rates else "-"
        demos = "MISSING" if r["missing"] else os.path.basename(p["demos"])
        print(f"{r['id'] or '(no demos)':18s} {p['env_id']:28s} {p['method']:16s} {p['seed']:>4} {p['frames']:>9d} "
              f"{when:>11s}  {demos}")
    ready = len(res["planned"])
    print(f"{ready} cells ready to run under {out}" + (f", {len(rows) - ready} more once their demos exist"
                                                       if len(rows) > ready else "") + " (nothing run: --dry-run)")
    if rates:
        print(f"estimated time, one cell at a time on this machine: {format_duration(total)} (training steps only; "
              "see otil.experiments.estimate)")
    missing = {r["params"]["env_id"]: r["missing"] for r in rows if r["missing"]}
    for env_id, message in missing.items():
        print(f"{env_id}: {message}")


def _sweep(args: argparse.Namespace) -> int:
    from otil.experiments import sweep as sw

    engine = dict(engine=args.engine, workers=args.workers, threads=args.threads_per_run, address=args.address,
                  cpus_per_run=args.cpus_per_run, gpus_per_run=args.gpus_per_run, progress=not args.no_progress,
                  batch_seeds=args.batch_seeds, **_wandb_kwargs(args),
                  slurm={"cluster": args.submitit_cluster, "partition": args.slurm_partition, "time_min": args.slurm_time,
                         "signal_delay_s": args.slurm_signal_delay, "requeues": args.slurm_requeues})
    if args.resume:
        res = sw.resume(args.resume, **engine)
    else:
        if not args.out:
            args.subparser.error("--out SWEEP_DIR is required (or --resume SWEEP_DIR)")
        demos: str | dict[str, str] | None = None
        if args.demos:  # FILE, DIR, or ENV=FILE pairs
            pairs = [d.split("=", 1) for d in args.demos if "=" in d]
            demos = dict(pairs) if pairs else args.demos[0]
        defaults: dict = {k: v for k, v in (("eval_every", args.eval_every), ("eval_episodes", args.eval_episodes),
                                            ("checkpoint_every", args.checkpoint_every),
                                            ("action_repeat", args.action_repeat), ("device", args.device)) if v is not None}
        defaults["agent_overrides"] = _agent_pairs(args.agent, "sweep")
        seeds = _seeds(args.seeds) if args.seeds and not args.seeds.isdigit() else (int(args.seeds) if args.seeds else None)
        tasks = [t for part in args.tasks or [] for t in part.split(",") if t]
        res = sw.sweep(args.out, grid=args.grid or [], suites=args.suite, tasks=tasks or None, frames=args.frames,
                       seeds=seeds, demos=demos, defaults=defaults, dry_run=args.dry_run, **engine)
        if args.dry_run:
            _print_plan(res, args.out, estimate=not args.no_estimate, progress=not args.no_progress)
            return 0
    c = res["counts"]
    out = res["out"]
    print(f"sweep {out}: {c['done']} done, {c['failed']} failed, {c['interrupted']} interrupted, "
          f"{c['pending']} not started ({res['wall_s']:.0f} s)")
    for cid in res["cells"]["failed"]:
        print(f"  failed: {cid}: see {os.path.join(out, 'cells', cid, 'error.txt')}")
    if res["stopped"] or c["interrupted"] or c["pending"]:
        print(f"continue with: otil sweep --resume {out}")
        return 130
    print(f"report: otil report {out}")
    return 1 if c["failed"] else 0


def _figure(args: argparse.Namespace) -> int:
    from otil.experiments import figures

    if args.number == "2":
        if not args.run:
            raise UsageError("--run RUN_DIR is required (a run of otil train from states)")
        res = figures.figure2(args.run, args.out or "figure2.png")
        print(f"sigma_min in [{res['std_min'][0]:.3g}, {res['std_min'][1]:.3g}], sigma_max in "
              f"[{res['std_max'][0]:.3g}, {res['std_max'][1]:.3g}] over {res['points']} episodes; wrote {res['plot']}")
    else:
        res = figures.figure3(args.out or "figure3.png")
        print("mean-aggregated OT reward (sq. Euclidean cost, EMD, identity squashing; Prop. 3):")
        for name, r in res["rewards"].items():
            print(f"  {name:11s} {r:8.3f}")
        print(f"the barycenter scores best yet stays within radius {res['barycenter_radius']:.2f} of the origin, "
              f"unlike every demo (radius 1); wrote {res['plot']}")
    return 0
