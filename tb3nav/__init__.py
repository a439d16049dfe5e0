"""tb3nav: a learned (Double DQN) local planner for TurtleBot3, from training to the robot.

Subpackages (each a top-level folder of the repository):

- ``tb3nav.runtime``  the deployable core (numpy + onnxruntime): policy contract, scan
  reduction, state, ONNX policy, safety guard, controller, rclpy node.
- ``tb3nav.sim``      vectorized TurtleBot3 simulator and gymnasium envs.
- ``tb3nav.training`` DDQN training and evaluation (torch).
- ``tb3nav.export``   checkpoint -> ONNX with the contract in its metadata.
- ``tb3nav.bridge``   ROS 2 over Zenoh (rmw_zenoh wire format) and the mock robot.

Importing this package imports nothing heavy.
"""

__version__ = "0.1.0"
