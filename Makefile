# touchwild: set-up, the main job and the tests. `make setup` is idempotent.
PYTHON ?= python3.11
VENV   ?= .venv
BIN    := $(VENV)/bin
LEROBOT := lerobot==0.4.4
# the stages run `touchwild ...` and `dvc ...`: the venv's commands come first on PATH
export PATH := $(abspath $(BIN)):$(PATH)
APT_PACKAGES := libzbar0 libegl1 libosmesa6 libgl1 ffmpeg \
	gcc-avr avr-libc arduino-core-avr arduino-mk chromium chromium-driver

.PHONY: setup system venv run test test-fast ui clean

setup: system venv

system:
	@if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	  missing=$$(for p in $(APT_PACKAGES); do dpkg -s $$p >/dev/null 2>&1 || echo $$p; done); \
	  if [ -n "$$missing" ]; then apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $$missing; fi; \
	else echo "not root: install these Debian packages yourself: $(APT_PACKAGES)"; fi

venv: $(BIN)/touchwild

$(BIN)/touchwild: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q torch==2.14.1 torchvision==0.29.1
	$(BIN)/pip install -q -e '.[interop]'
	@# lerobot's code without its pins (torch<2.11): its dataset code runs on this torch (docs/interop.md)
	$(BIN)/pip install -q --no-deps $(LEROBOT)
	touch $@

# The main job on the embedded default: simulated sessions through the whole DVC graph, on CPU.
run: setup
	MUJOCO_GL=egl $(BIN)/dvc repro

test: setup
	MUJOCO_GL=egl $(BIN)/python -m pytest -q

test-fast: setup
	MUJOCO_GL=egl $(BIN)/python -m pytest -q -m "not slow"

# Dagster webserver + MLflow UI on 127.0.0.1 (addresses printed).
ui: setup
	$(BIN)/touchwild ui

clean:
	rm -rf out data/raw/sim reports/sync .dvc/cache mlruns mlflow.db
