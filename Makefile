# tb3nav: the two commands a newcomer needs are `make demo` and `make test`.
# Both create .venv (Python 3.11 or the python3 on PATH) and install what they need.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.tb3nav-installed
# CPU build of torch, installed before anything that depends on torch so no CUDA build is pulled.
TORCH  := torch==2.13.0

.PHONY: setup test demo bench clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)

$(STAMP): pyproject.toml setup.py | $(BIN)/python
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet $(TORCH)
	$(BIN)/python -m pip install --quiet -e '.[dev,sweep]'  # dev includes ros: rclpy + messages (Fast DDS) from the index; sweep: Ray
	touch $(STAMP)

setup: $(STAMP)

# The live ROS 2 tests keep DDS on loopback (tests/conftest.py sets the Fast DDS profile
# runtime/config/fastdds-localhost.xml and a random ROS_DOMAIN_ID per test).
test: setup
	$(BIN)/python -m pytest -q

demo: setup
	$(BIN)/tb3nav demo

bench: setup
	$(BIN)/tb3nav bench all

clean:
	rm -rf $(VENV) build *.egg-info
