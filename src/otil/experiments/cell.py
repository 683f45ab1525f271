"""One sweep cell in its own process: ``python -m otil.experiments.cell PARAMS_JSON RUN_DIR THREADS``.

Runs :func:`otil.train.imitate.imitate` with the parameters in PARAMS_JSON,
resuming from ``RUN_DIR/checkpoint.pt`` when there is one. Exit codes: 0 the
run finished, 130 it was stopped (SIGINT / SIGTERM) and checkpointed, 1 it
failed, with the traceback in ``RUN_DIR/error.txt``.
"""

from __future__ import annotations

import json
import os
import sys
import traceback


def main(argv: list[str]) -> int:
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
        # the sweep owns its cell directories: a cell with no checkpoint (a failed attempt) starts over
        summary = imitate(out=run_dir, progress=False, resume=resume, overwrite=not resume, **params)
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
