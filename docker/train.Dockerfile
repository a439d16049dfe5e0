# syntax=docker/dockerfile:1
# CPU training image: python slim + the torch CPU wheel + tb3nav[train].
#   docker build -f docker/train.Dockerfile -t tb3nav-train:0.1.0 .
#   docker run --rm -v "$PWD/runs:/opt/tb3nav/runs" tb3nav-train:0.1.0 --stage 1 --out runs/stage1
FROM python:3.11.11-slim-bookworm

ARG TORCH_VERSION=2.13.0
SHELL ["/bin/bash", "-o", "pipefail", "-c"]

# torch first, from the CPU wheel index, so the train extra's torch range is already met and no
# CUDA build is pulled.
RUN pip install --no-cache-dir "torch==${TORCH_VERSION}" --index-url https://download.pytorch.org/whl/cpu

WORKDIR /opt/tb3nav
COPY pyproject.toml README.md ./
COPY tb3nav/ tb3nav/
COPY core/ core/
COPY runtime/ runtime/
COPY sim/ sim/
COPY training/ training/
COPY export/ export/
COPY bridge/ bridge/
COPY benchmarks/ benchmarks/
COPY docker/requirements-sim.txt docker/requirements-train.txt docker/
RUN pip install --no-cache-dir --requirement docker/requirements-train.txt \
 && pip install --no-cache-dir --no-deps .

RUN useradd --create-home --uid 10001 tb3nav && mkdir -p /opt/tb3nav/runs && chown tb3nav /opt/tb3nav/runs
USER 10001
VOLUME ["/opt/tb3nav/runs"]
ENV NUMBA_CACHE_DIR=/tmp/numba-cache

ENTRYPOINT ["tb3nav", "train"]
CMD ["--stage", "1", "--out", "runs/stage1"]
