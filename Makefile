# One command each: `make quickstart` (set up + run the main job), `make test`
# (set up + run the tests). Both create .venv with the CPU build of torch.
#
# torch is installed first, and which build is explicit: by default the CPU build (the local version
# +cpu exists only on PyTorch's CPU index). For a GPU, name a CUDA build and its index, e.g.
#   make setup TORCH=torch==2.13.0 TORCH_INDEX=https://download.pytorch.org/whl/cu128
# TORCH= (nothing) pins no torch: pip then picks one itself (from PyPI on Linux, a CUDA build).
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
TORCH ?= torch==2.13.0+cpu
TORCH_INDEX ?= https://download.pytorch.org/whl/cpu

.PHONY: setup quickstart test test-all docs bench bench-imitation bench-sweep demos gpu-prep clean

$(BIN)/otil: pyproject.toml
	$(PY) -m venv $(VENV)
	# torch first and pinned to a build: an unpinned torch from PyPI is a multi-GB CUDA build.
	$(if $(strip $(TORCH)),$(BIN)/pip install -q $(TORCH) $(if $(strip $(TORCH_INDEX)),--extra-index-url $(TORCH_INDEX)))
	$(BIN)/pip install -q -e ".[test,plot,dmc,atari,ray,sb3,minari,offline,wandb,slurm,docs]"
	touch $(BIN)/otil

setup: $(BIN)/otil

quickstart: setup
	$(BIN)/otil quickstart

# the suite in parallel, one process per core (at most 4): pytest-xdist; a module's tests stay in one
# process (--dist loadscope) so that its shared fixtures (reference runs) are made once
PYTEST_PARALLEL ?= -n auto --maxprocesses 4 --dist loadscope

test: setup
	$(BIN)/python -m pytest $(PYTEST_PARALLEL)

docs: setup
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict

test-all: setup
	$(BIN)/python -m pytest $(PYTEST_PARALLEL) -m "slow or not slow"

bench: setup
	$(BIN)/python benchmarks/rewarder.py
	$(BIN)/pip install -q stable-baselines3
	$(BIN)/python benchmarks/throughput.py

# Sample efficiency of otil / pwil / dac / sil (3 seeds, about 50 min) and the pixel / Atari smoke runs.
bench-imitation: setup
	$(BIN)/python benchmarks/imitation.py --action-repeat 8 --frames 100000
	$(BIN)/python benchmarks/imitation_smoke.py

# Sweep overhead against the same runs by hand (about 3 min), and the ablations of Figures 7, 11, 12 (about 50 min).
bench-sweep: setup
	$(BIN)/python benchmarks/sweep_overhead.py
	$(BIN)/otil sweep --out benchmarks/out/ablations --suite cost --suite top-k --suite squashing \
	  --tasks dmc:cartpole_swingup --seeds 3 --frames 100000 --action-repeat 8 --eval-every 10000 \
	  --agent hidden_dim=256 --agent lr=1e-3 --agent seed_frames=4000 --no-progress
	$(BIN)/otil report benchmarks/out/ablations

# Remake the shipped experts and demonstration sets: cartpole_swingup (about 30 min on 2 CPU cores),
# walker_walk (DDPG, 300k frames: about 25 min on one core), cheetah_run (DDPG, 1M frames: about 2 h on one core)
# finger_spin (DDPG with DrQ-v2's noise schedule for easy tasks, 500k frames: 56 min on one core beside
# other runs) and Freeway's DQN
# (450k frames: about 40 min on one core).
# Walker and cheetah demos are states only (with frames they would be 27 and 15 MB); 'otil demos --pixels'
# records the frames on demand. data/demos/walker_walk_sac765.npz and cheetah_run_sac690.npz are the earlier
# sets (SAC experts, 765 and 690), kept so that the benchmarks measured on them can be rerun.
demos: setup
	$(BIN)/otil rl --env dmc:cartpole_swingup --frames 200000 --hidden-dim 256 --seed 0 --out experts/cartpole_swingup --overwrite --no-progress
	$(BIN)/otil expert --env dmc:walker_walk --backbone ddpg --hidden-dim 256 --lr 3e-4 --seed-frames 4000 \
	  --frames 300000 --seeds 0 --out experts/walker_walk --no-progress
	$(BIN)/otil expert --env dmc:cheetah_run --backbone ddpg --hidden-dim 256 --lr 3e-4 --seed-frames 4000 \
	  --frames 1000000 --seeds 0 --out experts/cheetah_run --no-progress
	$(BIN)/otil expert --env dmc:finger_spin --backbone ddpg --hidden-dim 256 --lr 3e-4 --seed-frames 4000 \
	  --agent std_schedule_steps=100000 --frames 500000 --seeds 0 --out experts/finger_spin --no-progress
	$(BIN)/otil rl --config states-cpu --env dmc:reacher_easy --frames 150000 --eval-every 10000 --checkpoint-every 10000 \
	  --seeds 0,1 --out experts/reacher_easy --no-progress
	$(BIN)/otil rl --env atari:Freeway --frames 450000 --seed-frames 80000 --agent eps_frames=250000 \
	  --eval-every 100000 --eval-episodes 3 --checkpoint-every 500000 --seed 0 --out experts/Freeway --no-progress
	$(BIN)/otil export policy --run experts/Freeway --out data/experts/Freeway --overwrite  # its demos: 8 MB, made on demand
	# ship each expert policy-only (config, curve, summary and the networks acting needs: 0.3 MB, not 3.5 MB)
	$(BIN)/otil export policy --run experts/cartpole_swingup --out data/experts/cartpole_swingup --overwrite
	for t in walker_walk cheetah_run finger_spin reacher_easy; do \
	  $(BIN)/otil export policy --run experts/$$t/seed_0 --out data/experts/$$t --overwrite || exit 1; done
	$(BIN)/otil demos --expert data/experts/cartpole_swingup --num 10 --pixels --out src/otil/shipped/cartpole_swingup.npz --overwrite  # data/demos links here
	for t in walker_walk cheetah_run finger_spin reacher_easy; do \
	  $(BIN)/otil demos --expert data/experts/$$t --num 10 --out data/demos/$$t.npz --overwrite || exit 1; done

clean:
	rm -rf $(VENV) build site *.egg-info src/*.egg-info .pytest_cache

# What benchmarks/gpu_check.sh needs on a CUDA machine that cannot reach PyPI (its Python has torch):
# .gpu/site.tar.xz holds the cp312 wheels of the environments, unpacked, without dm_control's unused
# assets (soccer, walkers, dog: about 50 MB); .gpu/gl the EGL / GL loaders for MuJoCo's rendering.
GPU_WHEELS := dm-control==1.0.52 mujoco==4.0.1 mujoco-core==4.0.1 dm-env==1.6 dm-tree==0.1.10 labmaze==1.0.6 \
	pyopengl==3.1.10 glfw==2.11.1 gymnasium==1.4.0 farama-notifications==0.0.6 ale-py==0.12.1
GPU_PLATFORMS := $(foreach p,manylinux_2_28_x86_64 manylinux_2_27_x86_64 manylinux_2_24_x86_64 manylinux_2_17_x86_64 manylinux2014_x86_64,--platform $(p))
gpu-prep: setup
	rm -rf .gpu && mkdir -p .gpu/gl .gpu/site /tmp/otil-apt/partial
	$(BIN)/pip install -q --no-deps --no-compile --only-binary=:all: --python-version 3.12 --implementation cp \
	  $(GPU_PLATFORMS) --target .gpu/site $(GPU_WHEELS)
	cd .gpu/site && rm -rf dm_control/locomotion/soccer dm_control/locomotion/walkers/assets dm_control/suite/dog_assets \
	  dm_control/mujoco/testing dm_control/blender dm_control/mjcf/test_assets dm_control/suite/all_domains.png
	tar -C .gpu/site -cJf .gpu/site.tar.xz . && rm -rf .gpu/site
	apt-get -oAPT::Architecture=amd64 -oDir::State::Lists=/tmp/otil-apt update -qq
	cd .gpu/gl && apt-get -oAPT::Architecture=amd64 -oDir::State::Lists=/tmp/otil-apt download \
	  libvulkan1 libegl1 libglvnd0 libopengl0 libgl1 libglx0 libgles2
	du -sh .gpu
