# tb3nav with Docker Compose (run from the repository root: docker compose -f docker/compose.yaml ...)
#
# Default (no hardware): the mock robot and the runtime talk ROS 2 (rmw_zenoh wire format) over
# Zenoh on the compose network.
#   docker compose -f docker/compose.yaml up --build
#
# Profile "robot" (on the TurtleBot3's Raspberry Pi, host network): ROBOTIS's Jazzy bringup image
# (turtlebot3_node with TwistStamped cmd_vel, the LDS driver) plus the tb3nav ROS 2 node.
#   docker compose -f docker/compose.yaml --profile robot up bringup planner
name: tb3nav

services:
  mock-robot:
    build:
      context: ..
      dockerfile: docker/sim.Dockerfile
    image: tb3nav-sim:0.1.0
    command: ["mock-robot", "--stage", "2", "--listen", "tcp/0.0.0.0:7447"]
    restart: unless-stopped

  runtime:
    image: tb3nav-sim:0.1.0
    depends_on:
      - mock-robot
    command: ["run", "models/general.onnx", "--transport", "zenoh",
              "--connect", "tcp/mock-robot:7447", "--goal", "1.0,0.5"]
    restart: unless-stopped

  bringup:
    profiles: ["robot"]
    # ROBOTIS publishes only this rolling tag for the Jazzy SBC image.
    image: robotis/turtlebot3:jazzy-sbc-latest
    network_mode: host
    ipc: host
    privileged: true
    volumes:
      - /dev:/dev
    environment:
      - TURTLEBOT3_MODEL=burger
      - LDS_MODEL=LDS-01
      - ROS_DOMAIN_ID=30
    command: ["bash", "-c", "source /opt/ros/jazzy/setup.bash && source /root/turtlebot3_ws/install/setup.bash && ros2 launch turtlebot3_bringup robot.launch.py"]
    restart: unless-stopped

  planner:
    profiles: ["robot"]
    build:
      context: ..
      dockerfile: docker/robot.Dockerfile
    image: tb3nav-robot:0.1.0
    network_mode: host
    ipc: host
    environment:
      - ROS_DOMAIN_ID=30
    depends_on:
      - bringup
    restart: unless-stopped
