# hrljax: the commands a researcher types. `make setup` once, then `make test`.
SHELL := /bin/bash
PY    ?= python3.11
VENV  := .venv
BIN   := $(VENV)/bin
APT_PACKAGES := libosmesa6 libgl1 libegl1
export HRLJAX_CACHE_DIR ?= $(CURDIR)/.cache/xla

.PHONY: setup test test-slow bench profile train reproduce video sweep ssg lint xml docs clean

## setup: Debian packages for offscreen rendering, .venv, the pinned stack, hrljax editable
setup:
	@missing=""; for p in $(APT_PACKAGES); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then \
	  echo "installing Debian packages:$$missing"; \
	  SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
	  $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq --no-install-recommends $$missing; \
	fi
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[dev]'
	$(BIN)/python -c "import hrljax, mujoco, jax; print('hrljax', hrljax.__version__, '| jax', jax.__version__, '| mujoco', mujoco.__version__)"

## test: the default suite (excludes @pytest.mark.slow); under 10 minutes cold on 2 cores (the 30
##       slowest tests are listed at the end, so a CI log shows where the time goes; each file runs
##       whole on one worker, so its tests share their compiled programs)
test:
	$(BIN)/python -m pytest -n 2 --dist loadfile -q --durations=30

## test-slow: only the long checks
test-slow:
	$(BIN)/python -m pytest -q -m slow

## bench: both physics backends (MJX, the C library through a callback) through the env API against
##        the MuJoCo C library alone, with compile times, every MJCF env -> benchmarks/envs/result.json, result.md
bench:
	$(BIN)/python -m experiments.bench_envs $(BENCH_ARGS)

## profile: where an env step's time goes: MJX by ablation -> benchmarks/envs/profile.json; the C
##          backend split into C physics, frame sensors, host conversion, callback, env logic
##          -> benchmarks/envs/profile_c.json
profile:
	$(BIN)/python -m experiments.profile_envs $(PROFILE_ARGS)
	$(BIN)/python -m experiments.profile_c $(PROFILE_C_ARGS)

## xml: regenerate the generated MJCF files (envs_xml/point, envs_xml/orchard, envs_xml/panda)
xml:
	$(BIN)/python -m hrljax.envs.point.build_xml
	$(BIN)/python -m hrljax.envs.orchard.build_xml
	$(BIN)/python -m hrljax.envs.panda.build_xml
	$(BIN)/python -m hrljax.envs.house.build_xml

## docs: the documentation site from docs/ (offline) -> .cache/site/index.html
docs:
	$(BIN)/mkdocs build --strict --quiet
	@echo "docs: .cache/site/index.html"

lint:
	$(BIN)/ruff check hrljax tests experiments

clean:
	rm -rf .cache .pytest_cache

## train: python -m hrljax.train --env $(ENV) --algo $(ALGO) $(ARGS)
##        ENV=orchard with no ALGO runs the orchard study's whole pipeline (hrljax.pipelines.orchard):
##        four workers, HDDPG, HPPO, DDPG, PPO, evaluation -> runs/studies/orchard/{result.json,result.md}, a video
##        ENV=panda ALGO=hybrid runs the Panda study (hrljax.pipelines.panda): monolithic DDPG,
##        the two sub-controllers, evaluation and sweeps -> runs/studies/panda/, figures, a video
##        ENV=control ALGO=study runs the control study (hrljax.pipelines.control): PID hand, ZN and
##        gradient-tuned against DDPG direct, Δu reward, one-step/online tuning and output adjustment
##        -> runs/studies/control/, figures
##        (make reproduce STUDY=orchard|panda|control writes the committed record, benchmarks/<study>/)
ENV  ?= point_maze
ALGO ?=
ARGS ?=
train:
ifeq ($(ENV)$(ALGO),orchard)
	$(BIN)/python -m hrljax.pipelines.orchard $(ARGS)
else ifeq ($(ENV)/$(ALGO),panda/hybrid)
	$(BIN)/python -m hrljax.pipelines.panda $(ARGS)
else ifeq ($(ENV)/$(ALGO),control/study)
	$(BIN)/python -m hrljax.pipelines.control $(ARGS)
else ifeq ($(ENV),panda)
	@echo "ENV=panda needs ALGO=hybrid (the whole study); single runs use panda_reach_avoid, panda_reach or panda_avoid"; exit 2
else
	$(BIN)/python -m hrljax.train --env $(ENV) --algo $(or $(ALGO),td3) $(ARGS)
endif

## video: render a trained run's episode: make video RUN=runs/orchard/hddpg/<name> [ARGS="--out x.gif"]
RUN ?=
video:
	@test -n "$(RUN)" || { echo "make video needs RUN=<run directory> (runs/<env>/<algo>/<name>)"; exit 2; }
	$(BIN)/python -m hrljax.video --run $(RUN) $(ARGS)

## sweep: safety/security/generalisation sweep of every trained agent under runs/$(ENV)
##        (or those in AGENTS) -> runs/$(ENV)/sweep/{sweep.json,*.png}
AGENTS ?=
sweep:
	$(BIN)/python -m hrljax.eval.sweep --env $(ENV) $(if $(AGENTS),--agents $(AGENTS)) $(ARGS)

## ssg: the dissertation's full SSG set (train what is missing, sweep, figures, summary)
##      -> benchmarks/ssg/ (result.json, result.md, figures)
ssg:
	$(BIN)/python -m experiments.ssg $(ARGS)

## reproduce: a study's canonical result, updated in place -> benchmarks/$(STUDY)/
##            (make reproduce STUDY=orchard|panda|control|navigation; `make train` writes under runs/)
STUDIES := orchard panda control navigation
STUDY ?=
reproduce:
	@case " $(STUDIES) " in *" $(STUDY) "*) ;; *) echo "make reproduce needs STUDY=<one of: $(STUDIES)>"; exit 2;; esac
	$(BIN)/python -m hrljax.pipelines.$(STUDY) --out benchmarks/$(STUDY) $(ARGS)
