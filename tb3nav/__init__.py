"""tb3nav: a learned (Double DQN) local planner for TurtleBot3, from training to the robot.

Subpackages (each a top-level folder of the repository): ``tb3nav.core`` (the policy contract,
scan reduction, state: shared by all), ``tb3nav.runtime`` (the robot process: numpy +
onnxruntime), ``tb3nav.sim`` (the vectorized simulator, gymnasium envs), ``tb3nav.training``
(torch), ``tb3nav.export`` (checkpoint -> ONNX with the contract inside), ``tb3nav.bridge`` (ROS 2
over Zenoh, the mock robot), ``tb3nav.benchmarks``. Importing this package imports nothing heavy."""

__version__ = "0.1.0"
