# syntax=docker/dockerfile:1
# No-hardware image: the mock robot (simulator behind ROS 2 topics over Zenoh) and the runtime's
# Zenoh transport. No torch, no ROS install.
#   docker build -f docker/sim.Dockerfile -t tb3nav-sim:0.1.0 .
FROM python:3.11.11-slim-bookworm

SHELL ["/bin/bash", "-o", "pipefail", "-c"]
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
COPY docker/requirements-sim.txt docker/
RUN pip install --no-cache-dir --requirement docker/requirements-sim.txt \
 && pip install --no-cache-dir --no-deps .
COPY models/ models/

RUN useradd --create-home --uid 10001 tb3nav
USER 10001
ENV NUMBA_CACHE_DIR=/tmp/numba-cache

ENTRYPOINT ["tb3nav"]
CMD ["mock-robot", "--stage", "2", "--listen", "tcp/0.0.0.0:7447"]
