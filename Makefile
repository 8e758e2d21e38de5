# depthnav: the contract. `make demo` and `make test` install what is missing first.
SHELL := /bin/bash
VENV := .venv
PY := $(VENV)/bin/python
DEPTHNAV := $(VENV)/bin/depthnav
# Headless rendering (EGL, with OSMesa as the fallback) and HDF5 command-line tools.
APT_PACKAGES := libegl1 libegl-mesa0 libgl1 libgl1-mesa-dri libosmesa6 hdf5-tools
DEMO_DIR := data/demo
# The training benchmark's paper-config file (10,000 samples, about 16 s to make, kept for reruns).
BENCH_TRAIN_DATA := data/bench/train10k.h5

.PHONY: install system-packages demo test bench bench-check robustness architectures stack models dagger backdrop robot gym clean

install: system-packages $(VENV)/.installed

system-packages:
	@missing=""; for p in $(APT_PACKAGES); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then \
	  echo "installing Debian packages:$$missing"; \
	  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $$missing >/dev/null \
	    || { echo "error: could not install$$missing with apt-get (run as root, or install them yourself)"; exit 1; }; \
	fi

$(VENV)/.installed: pyproject.toml
	test -x $(PY) || python3 -m venv $(VENV)
	$(PY) -m pip install -q --disable-pip-version-check -e '.[learn,onnx,ros,cluster,test,gym]'
	touch $@

demo: install
	mkdir -p $(DEMO_DIR)
	$(DEPTHNAV) generate --config configs/generate_tiny.yaml --split train --out $(DEMO_DIR)/train.h5 --workers 2 --overwrite
	$(DEPTHNAV) generate --config configs/generate_tiny.yaml --split test --samples 20 --out $(DEMO_DIR)/test.h5 --overwrite
	$(DEPTHNAV) inspect $(DEMO_DIR)/train.h5 --png $(DEMO_DIR)/train_sample0.png --index 0
	# The compact network needs no pretrained weights, so the demo runs offline too.
	$(DEPTHNAV) train --config configs/train_tiny.yaml --data $(DEMO_DIR)/train.h5 --val $(DEMO_DIR)/test.h5 \
	  --out $(DEMO_DIR)/run --arch compact --head collision_free --epochs 3 --overwrite
	$(DEPTHNAV) evaluate --checkpoint $(DEMO_DIR)/run/best.pt --data $(DEMO_DIR)/test.h5 --json $(DEMO_DIR)/eval.json
	$(DEPTHNAV) export --checkpoint $(DEMO_DIR)/run/best.pt --out $(DEMO_DIR)/model.pt --overwrite
	$(DEPTHNAV) predict $(DEMO_DIR)/test.h5:0 --model $(DEMO_DIR)/model.pt --goal 8,0 --png $(DEMO_DIR)/predict.png
	$(DEPTHNAV) navigate --model $(DEMO_DIR)/model.pt --planners exhaustive,learned_to_goal,learned_gaussian \
	  --barrels 3,5 --scenes 2 --out $(DEMO_DIR)/navigate --workers 2 --episode 0 --overwrite

# Two worker processes (pytest-xdist), one per core; the torchrun tests share one worker, so their
# ranks never compete with each other. Plain `pytest` runs the same suite in one process.
TEST_WORKERS ?= 2

test: install
	$(PY) -m pytest -q -n $(TEST_WORKERS) --dist loadgroup

bench: install
	$(DEPTHNAV) bench generate --samples 4000
	test -f $(BENCH_TRAIN_DATA) || { mkdir -p $(dir $(BENCH_TRAIN_DATA)) && $(DEPTHNAV) generate \
	  --config configs/generate.yaml --samples 10000 --out $(BENCH_TRAIN_DATA) --workers 2; }
	$(DEPTHNAV) bench train --arch alexnet --data $(BENCH_TRAIN_DATA)
	$(DEPTHNAV) bench train --arch compact --batch-size 256 --data $(BENCH_TRAIN_DATA)
	$(DEPTHNAV) bench export --arch alexnet
	$(DEPTHNAV) bench export --arch compact
	$(DEPTHNAV) bench inference
	$(PY) -m depthnav.deploy.bench_predict
	$(PY) -m depthnav.navigate.bench_record
	$(PY) -m depthnav.envs.bench
	$(DEPTHNAV) bench dask --samples 4000
	$(DEPTHNAV) bench ddp --arch compact
	$(DEPTHNAV) bench world
	$(DEPTHNAV) bench navigate --arch compact
	$(DEPTHNAV) bench navigate --arch alexnet --scenes 2

# Every benchmark at a small size with --check: runs them all, then fails if any missed a printed
# target (or failed). About two minutes on 2 cores; not part of `make test`; timings want a quiet machine.
BENCH_CHECKS := "generate --samples 200" \
  "train --arch compact --steps 3 --batch-size 64" "train --arch alexnet --steps 3 --batch-size 32" \
  "export --arch compact --repeats 5" "export --arch alexnet --repeats 5" "inference --calls 200" \
  "world --repeats 3" "navigate --scenes 1 --barrels 3"

bench-check: install
	@status=0; failed=""; \
	for args in $(BENCH_CHECKS); do \
	  echo "== depthnav bench $$args --check"; \
	  $(DEPTHNAV) bench $$args --check || { status=1; failed="$$failed; bench $$args"; }; \
	done; \
	if [ $$status -ne 0 ]; then echo "bench-check: missed a target or failed:$${failed#;}" >&2; fi; \
	exit $$status

# The README's robustness table: two compact collision-free models (clean and --augment kinect) on
# 8,000 cans samples, evaluated on 1,000 held-out images under each noise, and navigated 50 forest
# scenes per barrel count with a clean and a kinect sensor. About 40 minutes on 2 cores. Its data are
# rendered with gl, as when the README's table was measured (the default is now analytic).
ROBUST := data/robustness
ROBUST_NAV := --planners learned_to_goal --barrels 5,7 --scenes 50 --renderer raycast --workers 2 \
  --set planner.costmap.min_height=0.05 --overwrite

robustness: install
	mkdir -p $(ROBUST)
	test -f $(ROBUST)/train.h5 || $(DEPTHNAV) generate --config configs/generate.yaml --renderer gl --samples 8000 \
	  --seed 0 --out $(ROBUST)/train.h5 --workers 2
	test -f $(ROBUST)/test.h5 || $(DEPTHNAV) generate --config configs/generate.yaml --renderer gl --samples 1000 \
	  --seed 0 --split test --out $(ROBUST)/test.h5 --workers 2
	for aug in none kinect; do \
	  $(DEPTHNAV) train --config configs/train.yaml --arch compact --head collision_free --epochs 12 --batch-size 600 --seed 0 \
	    --augment $$aug --data $(ROBUST)/train.h5 --val $(ROBUST)/test.h5 --out $(ROBUST)/run_$$aug --overwrite && \
	  $(DEPTHNAV) export --checkpoint $(ROBUST)/run_$$aug/best.pt --out $(ROBUST)/model_$$aug.pt --overwrite || exit 1; \
	done
	$(DEPTHNAV) evaluate --checkpoint $(ROBUST)/run_none/best.pt --checkpoint $(ROBUST)/run_kinect/best.pt \
	  --data $(ROBUST)/test.h5 --noise none,kinect,kinect_heavy --json $(ROBUST)/eval.json
	for aug in none kinect; do for sensor in none kinect; do \
	  $(DEPTHNAV) navigate --model $(ROBUST)/model_$$aug.pt $(ROBUST_NAV) --set sensor_noise=$$sensor \
	    --out $(ROBUST)/nav_$${aug}_$$sensor || exit 1; \
	done; done

# The README's architecture table (issue 20): the compact network beside compact_small (half the
# channels), each trained 12 epochs on the same 8,000 cans samples, evaluated on 1,000 held-out
# images, exported to ONNX, timed at batch 1 on one thread in every runtime, and driven by the
# learned to-goal planner through 30 forest scenes at 5 and 7 barrels. About 15 minutes.
ARCH_DIR := data/architectures

architectures: install
	mkdir -p $(ARCH_DIR)
	test -f $(ARCH_DIR)/train.h5 || $(DEPTHNAV) generate --config configs/generate.yaml --samples 8000 --seed 0 \
	  --out $(ARCH_DIR)/train.h5 --workers 2
	test -f $(ARCH_DIR)/test.h5 || $(DEPTHNAV) generate --config configs/generate.yaml --samples 1000 --seed 0 \
	  --split test --out $(ARCH_DIR)/test.h5 --workers 2
	for arch in compact compact_small; do \
	  $(DEPTHNAV) train --config configs/train.yaml --arch $$arch --head collision_free --epochs 12 --batch-size 600 --seed 0 \
	    --data $(ARCH_DIR)/train.h5 --val $(ARCH_DIR)/test.h5 --out $(ARCH_DIR)/run_$$arch --overwrite && \
	  $(DEPTHNAV) export --checkpoint $(ARCH_DIR)/run_$$arch/best.pt --out $(ARCH_DIR)/model_$$arch.pt --overwrite && \
	  $(DEPTHNAV) export --checkpoint $(ARCH_DIR)/run_$$arch/best.pt --format onnx --out $(ARCH_DIR)/model_$$arch.onnx \
	    --overwrite || exit 1; \
	done
	$(DEPTHNAV) evaluate --checkpoint $(ARCH_DIR)/run_compact/best.pt --checkpoint $(ARCH_DIR)/run_compact_small/best.pt \
	  --data $(ARCH_DIR)/test.h5 --json $(ARCH_DIR)/eval.json
	$(DEPTHNAV) bench inference --archs compact,compact_small
	for arch in compact compact_small; do \
	  $(DEPTHNAV) navigate --model $(ARCH_DIR)/model_$$arch.onnx --planners learned_to_goal --barrels 5,7 --scenes 30 \
	    --workers 2 --out $(ARCH_DIR)/nav_$$arch --overwrite || exit 1; \
	done

# The README's navigation-stack table (issue 21): every planner, both knowledge modes, under five
# stacks (the paper's: walls-only map, no recovery, no memory; the seen global map alone; with
# Nav2's recoveries; with depthnav's visual recovery; and with the egocylindrical memory and
# ray-traced clearing too), in both Sector Worlds, the indoor world file and the forest at 7-16 barrels, and
# with the Kinect noise model; the architectures recipe's compact model. A finished run is kept
# (delete its directory to run it again). About an hour and a quarter on 2 cores.
STACK_DIR := data/stack
STACK_MODEL := $(ARCH_DIR)/model_compact.onnx
STACK_RUN := --model $(STACK_MODEL) --planners exhaustive,dwa,mppi,learned_to_goal,learned_gaussian --seed 1 \
  --workers 2 --overwrite
SEEN := --set planner.global_map=seen --set planner.learned.fallback=widen
STACKS := "paper|" "seen|$(SEEN)" "nav2|$(SEEN) --set planner.recovery=nav2" \
  "visual|$(SEEN) --set planner.recovery=visual" \
  "memory|$(SEEN) --set planner.recovery=visual --set planner.memory=egocylindrical --set planner.costmap.clearing_range=3"
STACK_WORLDS := "sector_sparse|--world sector_sparse" "sector_dense|--world sector_dense" \
  "indoor|--world configs/worlds/indoor.yaml" "forest|--barrels 7,10,13,16 --scenes 50" \
  "sector_sparse_kinect|--world sector_sparse --set sensor_noise=kinect --set planner.costmap.min_height=0.05"

stack: install
	test -f $(STACK_MODEL) || $(MAKE) architectures
	for world in $(STACK_WORLDS); do for stack in $(STACKS); do \
	  out=$(STACK_DIR)/$${world%%|*}/$${stack%%|*}; mkdir -p $(STACK_DIR)/$${world%%|*}; \
	  test -f $$out/episodes.csv || $(DEPTHNAV) navigate $(STACK_RUN) $${world#*|} $${stack#*|} --out $$out \
	    > /dev/null || exit 1; \
	done; done
	$(PY) -m depthnav.navigate.stack_table $(STACK_DIR)

# The models the README's tables use, from scratch with fixed seeds (issue 22): the compact
# collision-free network on 8,000 start-pose samples of cans (the paper's scenes), of mixed objects,
# and of mixed objects with --augment kinect, each checked on 1,000 held-out samples of its kind;
# then the DAgger model (`make dagger`). Finished files are kept (delete one to make it again).
MODELS := data/models
MODEL_TRAIN := --config configs/train.yaml --arch compact --head collision_free --epochs 12 --seed 0 --overwrite
MODEL_SETS := "cans|" "mixed|--set scene.family=mixed"
MODEL_RUNS := "cans|cans|none" "mixed|mixed|none" "mixed_kinect|mixed|kinect"

models: install
	mkdir -p $(MODELS)
	for set in $(MODEL_SETS); do name=$${set%%|*}; \
	  test -f $(MODELS)/$${name}_train.h5 || $(DEPTHNAV) generate --config configs/generate.yaml --samples 8000 --seed 0 \
	    $${set#*|} --out $(MODELS)/$${name}_train.h5 --workers 2 || exit 1; \
	  test -f $(MODELS)/$${name}_test.h5 || $(DEPTHNAV) generate --config configs/generate.yaml --samples 1000 --seed 0 \
	    --split test $${set#*|} --out $(MODELS)/$${name}_test.h5 --workers 2 || exit 1; \
	done
	for run in $(MODEL_RUNS); do name=$${run%%|*}; rest=$${run#*|}; data=$${rest%%|*}; aug=$${rest#*|}; \
	  test -f $(MODELS)/$$name.onnx || { \
	    $(DEPTHNAV) train $(MODEL_TRAIN) --augment $$aug --data $(MODELS)/$${data}_train.h5 \
	      --val $(MODELS)/$${data}_test.h5 --out $(MODELS)/run_$$name && \
	    $(DEPTHNAV) export --checkpoint $(MODELS)/run_$$name/best.pt --out $(MODELS)/$$name.pt --overwrite && \
	    $(DEPTHNAV) export --checkpoint $(MODELS)/run_$$name/best.pt --format onnx --out $(MODELS)/$$name.onnx \
	      --overwrite; } || exit 1; \
	done
	$(MAKE) dagger

# DAgger (Ross, Gordon and Bagnell 2011) with the commands of issue 22: iteration i drives model i
# (learned to-goal, PiPS, the paper's stack) through the training worlds (the forest at 13 and 16
# barrels and sector_sparse, seed 0), renders and labels every state it visited (`generate
# --from-run`, with pose jitter), and trains model i+1 from scratch on the mixed start-pose set
# plus every on-policy file so far. Model 0 is `make models`' mixed model. Then every model is
# driven through held-out worlds (seed 1: sector_sparse, sector_dense, the indoor world file, the
# forest at 13 and 16 barrels) under the paper's stack and the full one of `make stack` (seen map,
# visual recovery, memory), and evaluated offline on start-pose and on-policy test images (a
# seed-1 drive of model 0 in the training worlds), and `dagger_table` prints the README's table.
DAGGER := data/dagger
DAGGER_ITERATIONS := 2
DAGGER_NAV := --planners learned_to_goal --knowledge perception --workers 2 --overwrite
DAGGER_TRAIN_WORLDS := "forest|--barrels 13,16 --scenes 25" "sector_sparse|--world sector_sparse"
DAGGER_EVAL_WORLDS := "sector_sparse|--world sector_sparse" "sector_dense|--world sector_dense" \
  "indoor|--world configs/worlds/indoor.yaml" "forest|--barrels 13,16 --scenes 50"
DAGGER_FROM_RUN := --jitter 0.05,0.05,0.05 --workers 2 --overwrite
# Each on-policy file counts this many times per epoch (a drive yields about 1,000 states against
# the 8,000 start-pose samples: at 4 they are about a third of every epoch).
DAGGER_WEIGHT := 4
DAGGER_STACKS := "paper|" "memory|$(SEEN) --set planner.recovery=visual --set planner.memory=egocylindrical \
  --set planner.costmap.clearing_range=3"

dagger: install
	test -f $(MODELS)/mixed.pt || $(MAKE) models
	mkdir -p $(DAGGER)/iter0 $(DAGGER)/eval
	cp $(MODELS)/mixed.pt $(DAGGER)/iter0/model.pt
	$(MAKE) dagger-test-set
	data="--data $(MODELS)/mixed_train.h5"; weights=1; vals="--val $(MODELS)/mixed_test.h5"; \
	for world in $(DAGGER_TRAIN_WORLDS); do vals="$$vals --val $(DAGGER)/eval/onpolicy_test_$${world%%|*}.h5"; done; \
	for i in $$(seq 0 $$(( $(DAGGER_ITERATIONS) - 1 ))); do it=$(DAGGER)/iter$$i; next=$(DAGGER)/iter$$(( i + 1 )); \
	  mkdir -p $$next; \
	  for world in $(DAGGER_TRAIN_WORLDS); do name=$${world%%|*}; \
	    test -f $$it/nav_$$name/states.h5 || $(DEPTHNAV) navigate --model $$it/model.pt $(DAGGER_NAV) --seed 0 \
	      $${world#*|} --out $$it/nav_$$name > /dev/null || exit 1; \
	    test -f $$it/onpolicy_$$name.h5 || $(DEPTHNAV) generate --from-run $$it/nav_$$name $(DAGGER_FROM_RUN) \
	      --out $$it/onpolicy_$$name.h5 || exit 1; \
	    data="$$data --data $$it/onpolicy_$$name.h5"; weights="$$weights,$(DAGGER_WEIGHT)"; \
	  done; \
	  test -f $$next/model.pt || { $(DEPTHNAV) train $(MODEL_TRAIN) $$data --data-weights $$weights \
	      $$vals --out $$next/run && \
	    $(DEPTHNAV) export --checkpoint $$next/run/best.pt --out $$next/model.pt --overwrite; } || exit 1; \
	done
	cp $(DAGGER)/iter$(DAGGER_ITERATIONS)/model.pt $(MODELS)/dagger.pt
	$(MAKE) dagger-eval

# The held-out on-policy test images (model 0's seed-1 drives of the training worlds), and every
# DAgger model's offline metrics and held-out drives.
dagger-test-set: install
	mkdir -p $(DAGGER)/eval
	for world in $(DAGGER_TRAIN_WORLDS); do name=$${world%%|*}; \
	  test -f $(DAGGER)/eval/test_nav_$$name/states.h5 || $(DEPTHNAV) navigate --model $(DAGGER)/iter0/model.pt \
	    $(DAGGER_NAV) --seed 1 $${world#*|} --out $(DAGGER)/eval/test_nav_$$name > /dev/null || exit 1; \
	  test -f $(DAGGER)/eval/onpolicy_test_$$name.h5 || $(DEPTHNAV) generate --from-run $(DAGGER)/eval/test_nav_$$name \
	    --split test --workers 2 --out $(DAGGER)/eval/onpolicy_test_$$name.h5 || exit 1; \
	done

dagger-eval: install
	checkpoints="--checkpoint $(MODELS)/run_mixed/best.pt"; \
	for i in $$(seq 1 $(DAGGER_ITERATIONS)); do checkpoints="$$checkpoints --checkpoint $(DAGGER)/iter$$i/run/best.pt"; done; \
	$(DEPTHNAV) evaluate $$checkpoints --data $(MODELS)/mixed_test.h5 --json $(DAGGER)/eval/offline_0start.json \
	  > /dev/null || exit 1; \
	for world in $(DAGGER_TRAIN_WORLDS); do name=$${world%%|*}; \
	  $(DEPTHNAV) evaluate $$checkpoints --data $(DAGGER)/eval/onpolicy_test_$$name.h5 \
	    --json $(DAGGER)/eval/offline_onpolicy_$$name.json > /dev/null || exit 1; \
	done
	for i in $$(seq 0 $(DAGGER_ITERATIONS)); do for stack in $(DAGGER_STACKS); do for world in $(DAGGER_EVAL_WORLDS); do \
	  out=$(DAGGER)/eval/iter$$i/$${stack%%|*}/$${world%%|*}; mkdir -p $(DAGGER)/eval/iter$$i/$${stack%%|*}; \
	  test -f $$out/episodes.csv || $(DEPTHNAV) navigate --model $(DAGGER)/iter$$i/model.pt $(DAGGER_NAV) --seed 1 \
	    $${world#*|} $${stack#*|} --out $$out > /dev/null || exit 1; \
	done; done; done
	$(PY) -m depthnav.navigate.dagger_table $(DAGGER) $$(test -d $(STACK_DIR) && echo $(STACK_DIR))

# The README's backdrop table (issue 23): the compact collision-free network trained on cans scenes
# without and with backdrop walls (the same seeds: the same cans, the walls from their own stream),
# 4,000 training samples each, validated on 500 held-out samples of seed 1, and both models
# evaluated on 1,000 held-out cans samples of seed 0 without walls and with them. Finished data
# files are kept (delete one to make it again); the models are trained again every time. About
# 20 minutes on 2 cores (19 measured, beside other work).
BACKDROP_DIR := data/backdrop
BACKDROP_TRAIN := 4000
BACKDROP_SETS := "plain|" "walls|--set scene.backdrop=walls"
BACKDROP_SPLITS := "train|--samples $(BACKDROP_TRAIN) --seed 0" "val|--samples 500 --seed 1 --split test" \
  "test|--samples 1000 --seed 0 --split test"

backdrop: install
	mkdir -p $(BACKDROP_DIR)
	for set in $(BACKDROP_SETS); do name=$${set%%|*}; \
	  for split in $(BACKDROP_SPLITS); do out=$(BACKDROP_DIR)/$${name}_$${split%%|*}.h5; \
	    test -f $$out || $(DEPTHNAV) generate --config configs/generate.yaml $${split#*|} $${set#*|} \
	      --out $$out --workers 2 || exit 1; \
	  done; \
	  $(DEPTHNAV) train $(MODEL_TRAIN) --data $(BACKDROP_DIR)/$${name}_train.h5 --val $(BACKDROP_DIR)/$${name}_val.h5 \
	    --out $(BACKDROP_DIR)/run_$$name || exit 1; \
	done
	for set in $(BACKDROP_SETS); do name=$${set%%|*}; \
	  $(DEPTHNAV) evaluate --checkpoint $(BACKDROP_DIR)/run_plain/best.pt --checkpoint $(BACKDROP_DIR)/run_walls/best.pt \
	    --data $(BACKDROP_DIR)/$${name}_test.h5 --json $(BACKDROP_DIR)/eval_$$name.json || exit 1; \
	done

# The README's "Your own robot" figures (issue 23): the compact collision-free network for a
# D435-class camera (configs/cameras/d435.yaml at 160x120, 0.4 m up, 10 deg down; raycast, which
# draws tilted cameras) trained exactly as `make models` trains the paper-camera cans model
# (8,000 samples, 12 epochs, seed 0), both evaluated on 1,000 held-out samples of their own
# camera; how often the out-of-distribution check fires on held-out images of each model's own
# camera and of that camera 10 cm higher or tilted 10 deg more; and a simulated 640x480 bag of
# the D435 run through `predict` with both models. Needs `make models` (the paper-camera model).
ROBOT_DIR := data/robot
ROBOT_CAMERA := --camera-info configs/cameras/d435.yaml --set camera.mount_z=0.4 --set camera.pitch=0.1745 \
  --renderer raycast
ROBOT_OOD := "cans_high|--set camera.mount_z=0.397" "cans_high5|--set camera.mount_z=0.347" "cans_tilt|--set camera.pitch=0.1745 --renderer raycast" \
  "d435_high|$(ROBOT_CAMERA) --set camera.mount_z=0.5" "d435_tilt|$(ROBOT_CAMERA) --set camera.pitch=0.349"

robot: install
	test -f $(MODELS)/run_cans/best.pt || $(MAKE) models
	mkdir -p $(ROBOT_DIR)
	test -f $(ROBOT_DIR)/d435_train.h5 || $(DEPTHNAV) generate --config configs/generate.yaml $(ROBOT_CAMERA) \
	  --samples 8000 --seed 0 --out $(ROBOT_DIR)/d435_train.h5 --workers 2
	test -f $(ROBOT_DIR)/d435_test.h5 || $(DEPTHNAV) generate --config configs/generate.yaml $(ROBOT_CAMERA) \
	  --samples 1000 --seed 0 --split test --out $(ROBOT_DIR)/d435_test.h5 --workers 2
	test -f $(ROBOT_DIR)/run_d435/best.pt || $(DEPTHNAV) train $(MODEL_TRAIN) --augment none \
	  --data $(ROBOT_DIR)/d435_train.h5 --val $(ROBOT_DIR)/d435_test.h5 --out $(ROBOT_DIR)/run_d435
	for name in cans d435; do run=$(ROBOT_DIR)/run_d435; test $$name = cans && run=$(MODELS)/run_cans; \
	  $(DEPTHNAV) export --checkpoint $$run/best.pt --format onnx --out $(ROBOT_DIR)/$$name.onnx --overwrite || exit 1; \
	done
	$(DEPTHNAV) evaluate --checkpoint $(MODELS)/run_cans/best.pt --data $(MODELS)/cans_test.h5 --json $(ROBOT_DIR)/eval_cans.json
	$(DEPTHNAV) evaluate --checkpoint $(ROBOT_DIR)/run_d435/best.pt --data $(ROBOT_DIR)/d435_test.h5 \
	  --json $(ROBOT_DIR)/eval_d435.json
	for set in $(ROBOT_OOD); do out=$(ROBOT_DIR)/$${set%%|*}.h5; test -f $$out || $(DEPTHNAV) generate \
	  --config configs/generate.yaml --samples 1000 --seed 0 --split test $${set#*|} --out $$out --workers 2 || exit 1; done
	$(PY) -m depthnav.deploy.bench_ood $(ROBOT_DIR)/cans.onnx $(MODELS)/cans_test.h5 $(ROBOT_DIR)/cans_high.h5 \
	  $(ROBOT_DIR)/cans_high5.h5 $(ROBOT_DIR)/cans_tilt.h5 | tee $(ROBOT_DIR)/ood_cans.md
	$(PY) -m depthnav.deploy.bench_ood $(ROBOT_DIR)/d435.onnx $(ROBOT_DIR)/d435_test.h5 $(ROBOT_DIR)/d435_high.h5 \
	  $(ROBOT_DIR)/d435_tilt.h5 | tee $(ROBOT_DIR)/ood_d435.md
	test -d $(ROBOT_DIR)/d435_bag || $(PY) -m depthnav.generate.sim_bag --camera-info configs/cameras/d435.yaml \
	  --set camera.mount_z=0.4 --set camera.pitch=0.1745 --frames 20 --out $(ROBOT_DIR)/d435_bag
	for name in d435 cans; do rm -f $(ROBOT_DIR)/bag_$$name.csv; $(DEPTHNAV) predict $(ROBOT_DIR)/d435_bag \
	  --model $(ROBOT_DIR)/$$name.onnx --csv $(ROBOT_DIR)/bag_$$name.csv || exit 1; done

# The README's PPO comparison (issue 24): a Stable-Baselines3 PPO agent trained GYM_STEPS steps on
# depthnav/Forest-v0 (7, 10 and 13 barrels, the cans model's robot and camera, seed 0), then it and
# the learned to-goal planner (the cans model, PiPS) on the same 20 held-out forest scenes (run seed
# 1) at 10 and at 13 barrels. A trained agent is kept (delete data/gym/ppo to train again). About
# 15 minutes on 2 cores (50,000 steps at about 80 a second, then 80 evaluation episodes).
GYM := data/gym
GYM_MODEL := $(MODELS)/cans.onnx
GYM_STEPS := 50000
GYM_EVAL := --model $(GYM_MODEL) --episodes 20 --seed 1

gym: install
	test -f $(GYM_MODEL) || $(MAKE) models
	mkdir -p $(GYM)
	test -f $(GYM)/ppo/ppo.zip || $(PY) examples/ppo_forest.py --steps $(GYM_STEPS) --barrels 7,10,13 \
	  --model $(GYM_MODEL) --out $(GYM)/ppo
	for b in 10 13; do \
	  $(PY) -m depthnav.envs.evaluate --ppo $(GYM)/ppo/ppo.zip $(GYM_EVAL) --barrels $$b --json $(GYM)/ppo_$$b.json && \
	  $(PY) -m depthnav.envs.evaluate --planner learned_to_goal $(GYM_EVAL) --barrels $$b \
	    --json $(GYM)/learned_to_goal_$$b.json || exit 1; \
	done

clean:
	rm -rf $(VENV) $(DEMO_DIR) .pytest_cache
