# syntax=docker/dockerfile:1
# tb3nav robot runtime for the TurtleBot3 SBC (Raspberry Pi 4, aarch64; also builds on amd64).
#
# ROS 2 Jazzy ros-base gives rclpy and the message packages; tb3nav adds only numpy (already in
# the base image) and onnxruntime in a venv that sees the system site-packages. No torch.
# Expected size: the base image (~750 MB arm64) + ~60 MB (onnxruntime and its few pure-Python
# dependencies, tb3nav itself, one 30 kB model).
#
# Build on the robot or cross-build:
#   docker buildx build --platform linux/arm64 -f docker/robot.Dockerfile -t tb3nav-robot:0.1.0 .
ARG ROS_IMAGE=ros:jazzy-ros-base-noble
FROM ${ROS_IMAGE}

ARG ONNXRUNTIME_VERSION=1.32.0
ARG MODEL=models/general.onnx
ARG ROBOT_MODEL=burger

SHELL ["/bin/bash", "-o", "pipefail", "-c"]

# python3-venv follows the base image's Python; pinning it would break every base image update.
# hadolint ignore=DL3008
RUN apt-get update \
 && apt-get install -y --no-install-recommends python3-venv \
 && rm -rf /var/lib/apt/lists/*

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

# Base install only (numpy + onnxruntime; PyYAML is the base image's python3-yaml): the robot path never imports torch, gymnasium or zenoh.
RUN python3 -m venv --system-site-packages /opt/tb3nav/venv \
 && /opt/tb3nav/venv/bin/pip install --no-cache-dir "onnxruntime==${ONNXRUNTIME_VERSION}" \
 && /opt/tb3nav/venv/bin/pip install --no-cache-dir --no-deps . \
 && rm -rf /opt/tb3nav/build

COPY ${MODEL} /opt/tb3nav/model.onnx
COPY runtime/config/ /opt/tb3nav/config/

RUN useradd --create-home --uid 10001 --shell /usr/sbin/nologin tb3nav
USER 10001

ENV TB3NAV_ROBOT_MODEL=${ROBOT_MODEL} \
    PATH=/opt/tb3nav/venv/bin:${PATH}

# The ros image's entrypoint sources /opt/ros/jazzy/setup.bash, then runs CMD.
ENTRYPOINT ["/ros_entrypoint.sh"]
CMD ["tb3nav", "run", "/opt/tb3nav/model.onnx", "--transport", "ros", \
     "--ros-args", "--params-file", "/opt/tb3nav/config/burger.yaml"]
