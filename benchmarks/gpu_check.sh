#!/usr/bin/env bash
# The GPU check of issue 4: the same code on CUDA, then otil from pixels on dmc:cartpole_swingup.
#
# Here (a machine with network):  make gpu-prep    # .gpu/: cp312 wheels unpacked and packed, EGL loaders
# There (a CUDA machine whose Python has torch, numpy, scipy, tensorboard, tqdm, matplotlib, opencv):
#     bash benchmarks/gpu_check.sh               # OUT=DIR for the logs (default gpu_out), PIXEL_MINUTES=6
# With the device tool: run(command="bash benchmarks/gpu_check.sh", carry=[".gpu"], timeout_s=600).
#
# 1. tests/test_cuda.py: every solver, preset rewarder and method on CUDA, checked against the CPU.
# 2. otil from pixels at the paper's settings (DrQ-v2 hidden 1024, batch 256, lr 1e-4, 12000 seed
#    frames; Table 2 rewarder) for PIXEL_MINUTES, stopped by SIGINT (the run checkpoints and exits
#    130); prints frames/s and the evaluation returns reached. Files: $OUT/pixels_*.
# 3. The seeds table of benchmarks/throughput.py on the device (issue 24): K = 1 and 10 SAC seeds in one
#    batched process against K processes, hidden 256 and 1024, float32 and bfloat16 products. $OUT/seeds.log.
# 4. Its compile table: eager against --compile reduce-overhead (torch.compile + CUDA graphs), K = 1 and 10,
#    hidden 256. $OUT/compile.log.
set -uo pipefail
OUT=${OUT:-gpu_out}
MINUTES=${PIXEL_MINUTES:-6}
DEVICE=${DEVICE:-cuda}  # DEVICE=cpu tries the script's flow on a machine without a GPU
mkdir -p "$OUT"
if [ -d .gpu/gl ]; then for f in .gpu/gl/*.deb; do dpkg -x "$f" /; done; ldconfig; fi
export PYTHONPATH=$PWD/src
if [ -f .gpu/site.tar.xz ]; then
  mkdir -p /tmp/otil-site && tar -C /tmp/otil-site -xJf .gpu/site.tar.xz && export PYTHONPATH=/tmp/otil-site:$PYTHONPATH
fi
export MUJOCO_GL=egl PYTHONUNBUFFERED=1
if [ "$DEVICE" = cuda ]; then
  nvidia-smi -L
  python -c "import torch; assert torch.cuda.is_available(), 'no CUDA device'; print('torch', torch.__version__, torch.cuda.get_device_name())" || exit 1
fi

python -m pytest -p no:cacheprovider -o addopts="" -q -x tests/test_cuda.py 2>&1 | tee "$OUT/test_cuda.log"
tests=${PIPESTATUS[0]}

run=/tmp/otil-pixels
rm -rf "$run"
timeout -s INT $((MINUTES * 60)) python -m otil.cli train --method otil --obs pixels --env dmc:cartpole_swingup \
  --demos data/demos/cartpole_swingup.npz --device "$DEVICE" --frames 500000 --eval-every 20000 \
  --out "$run" --no-progress > "$OUT/pixels_log.txt" 2>&1
echo "otil train exited with $? (124: stopped by the time limit, checkpoint saved)"
for f in config.json eval.csv train.csv summary.json; do [ -f "$run/$f" ] && cp "$run/$f" "$OUT/pixels_$f"; done
python - "$run" <<'PY'
import csv, os, sys
run = sys.argv[1]
train = list(csv.DictReader(open(os.path.join(run, "train.csv")))) if os.path.exists(os.path.join(run, "train.csv")) else []
evals = list(csv.DictReader(open(os.path.join(run, "eval.csv")))) if os.path.exists(os.path.join(run, "eval.csv")) else []
if train:
    last = train[-1]
    print(f"pixels: {last['frame']} frames in {float(last['wall_time']):.0f} s, {float(last['fps']):.1f} frames/s overall")
for r in evals:
    print(f"  eval at {r['frame']:>7s} frames: true return {float(r['eval_return']):.1f}")
PY
python benchmarks/throughput.py --seeds-only --device "$DEVICE" --hidden 256 1024 --seeds 1 10 --steps 500 \
  --seed-steps 600 2>&1 | tee "$OUT/seeds.log"
mode=$([ "$DEVICE" = cuda ] && echo reduce-overhead || echo default)
python benchmarks/throughput.py --compile "$mode" --device "$DEVICE" --hidden 256 --seeds 10 --steps 500 \
  --seed-steps 600 2>&1 | tee "$OUT/compile.log"
exit "$tests"
