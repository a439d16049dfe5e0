# tb3nav: the two commands a newcomer needs are `make demo` and `make test`.
# Both create .venv (Python 3.11, else the python3 on PATH) and install what they need:
#   make demo  -> tb3nav[demo]: numpy, onnxruntime, the simulator (numba, gymnasium, matplotlib)
#                 and the Zenoh bridge (eclipse-zenoh, rosbags, mcap). No torch, Ray or ROS wheels.
#   make test  -> everything: torch first, then tb3nav[dev,sweep] (training, export, ROS 2 wheels, Ray).
# torch: `torch==2.13.0` from the configured index. On a stock PyPI index for Linux x86_64 that
# is the CUDA build (with its nvidia-* wheels, several GB); for the CPU build give its index:
#   make test TORCH_INDEX=https://download.pytorch.org/whl/cpu
PYTHON      ?= $(shell command -v python3.11 || command -v python3)
VENV        := .venv
BIN         := $(VENV)/bin
PIP         := $(BIN)/python -m pip --quiet
TORCH       ?= torch==2.13.0
TORCH_INDEX ?=
DEMO_STAMP  := $(VENV)/.tb3nav-demo-installed
STAMP       := $(VENV)/.tb3nav-installed

.PHONY: setup setup-demo test demo bench clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(PIP) install --upgrade pip

$(DEMO_STAMP): pyproject.toml setup.py | $(BIN)/python
	$(PIP) install -e '.[demo]'
	touch $(DEMO_STAMP)

$(STAMP): pyproject.toml setup.py | $(BIN)/python
	$(PIP) install $(if $(TORCH_INDEX),--index-url $(TORCH_INDEX)) $(TORCH)
	$(PIP) install -e '.[dev,sweep]'  # dev includes ros: rclpy + messages (Fast DDS) from the index; sweep: Ray
	touch $(STAMP) $(DEMO_STAMP)

setup-demo: $(DEMO_STAMP)
setup: $(STAMP)

# The live ROS 2 tests keep DDS on loopback (tests/conftest.py sets the Fast DDS profile
# runtime/config/fastdds-localhost.xml and a random ROS_DOMAIN_ID per test).
test: setup
	$(BIN)/python -m pytest -q

demo: setup-demo
	$(BIN)/tb3nav demo

bench: setup
	$(BIN)/tb3nav bench all

clean:
	rm -rf $(VENV) build *.egg-info
