"""One sweep cell in its own process: ``python -m otil.experiments.cell PARAMS_JSON RUN_DIR THREADS``.

Runs [`otil.train.imitate.imitate`][otil.train.imitate.imitate] with the parameters in PARAMS_JSON,
resuming from ``RUN_DIR/checkpoint.pt`` when there is one. Exit codes: 0 the
run finished, 130 it was stopped (SIGINT / SIGTERM) and checkpointed, 1 it
failed, with the traceback in ``RUN_DIR/error.txt``.

``python -m otil.experiments.cell --seeds THREADS RUN_DIR...`` (``otil sweep --batch-seeds``) runs
cells that differ only in their seed as one group of seeds in this process ([`otil.train.seeds`][otil.train.seeds];
each ``RUN_DIR/params.json`` holds its cell's parameters), resumed when every cell has a checkpoint
and started over when none has; a group in between (an attempt that failed before its first
checkpoint) runs its cells one after the other. A failure is written to every cell's ``error.txt``.
"""

from __future__ import annotations

import json
import os
import sys
import traceback


def _params(run_dir: str) -> dict:
    with open(os.path.join(run_dir, "params.json")) as f:
        return json.load(f)


def _group(threads: str, run_dirs: list[str]) -> int:
    """Cells that differ only in their seed, trained as one batched group (see the module doc)."""
    try:
        import torch

        torch.set_num_threads(int(threads))
        from otil.train.checkpoint import CHECKPOINT
        from otil.train.imitate import imitate

        params = [_params(d) for d in run_dirs]
        rest = [{k: v for k, v in p.items() if k != "seed"} for p in params]
        if any(r != rest[0] for r in rest):
            raise ValueError("--seeds: the cells differ in more than their seed")
        have = [os.path.exists(os.path.join(d, CHECKPOINT)) for d in run_dirs]
        if any(have) and not all(have):
            print("otil cell: some of the group's cells have checkpoints and some not; running them one by one", flush=True)
            codes = [main([os.path.join(d, "params.json"), d, threads]) for d in run_dirs]
            return max(codes, key=lambda c: (c == 1, c == 130))
        resume = all(have)
        print(f"otil cell: {'resuming' if resume else 'starting'} {len(run_dirs)} seeds in one process: "
              f"{', '.join(run_dirs)}", flush=True)
        res = imitate(out=run_dirs[0], progress=False, resume=resume, overwrite=not resume, seeds=[p["seed"] for p in params],
                      seed_dirs=run_dirs, **rest[0])
    except KeyboardInterrupt:
        return 130
    except BaseException:  # noqa: BLE001 - every failure is the group's, recorded in each of its cells
        for d in run_dirs:
            with open(os.path.join(d, "error.txt"), "w") as f:
                f.write(traceback.format_exc())
        traceback.print_exc()
        return 1
    return 130 if res.get("interrupted") else 0


def main(argv: list[str]) -> int:
    if argv and argv[0] == "--seeds":
        return _group(argv[1], argv[2:])
    params_path, run_dir, threads = argv
    try:
        import torch

        torch.set_num_threads(int(threads))
        from otil.train.checkpoint import CHECKPOINT
        from otil.train.imitate import imitate

        with open(params_path) as f:
            params = json.load(f)
        resume = os.path.exists(os.path.join(run_dir, CHECKPOINT))
        print(f"otil cell: {'resuming' if resume else 'starting'} {run_dir}", flush=True)
        wandb = json.loads(os.environ["OTIL_WANDB"]) if os.environ.get("OTIL_WANDB") else None
        if wandb is not None:  # otil sweep --wandb: one W&B run per cell, named by its id
            wandb.setdefault("name", os.path.basename(os.path.abspath(run_dir)))
        # the sweep owns its cell directories: a cell with no checkpoint (a failed attempt) starts over
        summary = imitate(out=run_dir, progress=False, resume=resume, overwrite=not resume, wandb=wandb, **params)
    except KeyboardInterrupt:  # stopped before the loop's own handler was installed
        return 130
    except BaseException:  # noqa: BLE001 - every failure is the cell's, recorded for the sweep
        with open(os.path.join(run_dir, "error.txt"), "w") as f:
            f.write(traceback.format_exc())
        traceback.print_exc()
        return 1
    return 130 if summary.get("interrupted") else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
