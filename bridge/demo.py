"""The end-to-end demo: a mock robot and the runtime, two processes talking over Zenoh.

:func:`run_demo` starts ``tb3nav mock-robot`` (a peer on ``tcp/127.0.0.1:<free port>``, no
multicast) and ``tb3nav run --transport zenoh`` (a client), joins as a third client to send seeded
goals on ``goal_pose``, judges each by the mock robot's ground truth, records every topic to MCAP
and draws the trajectory; the children are always terminated. ``transport="ros"``: the same three
as rclpy nodes on a loopback-only Fast DDS graph in a random ROS domain."""

from __future__ import annotations

import json
import math
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable

from tb3nav.bridge import builders, codec, wire

REPO_ROOT = Path(__file__).resolve().parents[1]


@dataclass
class DemoConfig:
    """Demo parameters. Times in sim seconds unless named ``wall``."""

    stage: int = 1
    goals: int = 5
    rate_factor: float = 5.0
    seed: int = 0
    model: str | None = None          # default: models/general.onnx (every stage and map)
    out_dir: str = "out/demo"
    goal_timeout_s: float = 60.0      # sim seconds per goal
    startup_timeout_wall_s: float = 90.0
    lidar: str = "lds01"
    flavour: str = "rmw"
    cmd_vel: str = "stamped"          # TwistStamped (Jazzy) | twist
    namespace: str = "/"
    record: bool = True
    png: bool = True
    runtime_args: list[str] = field(default_factory=list)
    map_yaml: str | None = None       # a Nav2 map: the runtime plans on it (tb3nav run --map)
    start: tuple[float, float, float] | None = None  # start pose on the map (default: seeded)
    min_goal_distance_m: float = 5.0  # map goals: straight-line distance from the previous one
    transport: str = "zenoh"          # zenoh | ros (rclpy on DDS)
    lockstep_ms: float | None = None  # mock robot's --lockstep-ms (None: its default)
    view_port: int | None = None      # serve the live view (Foxglove WebSocket) on this port; None: off
    # argv that starts the runtime's `tb3nav` instead of this Python's `-m tb3nav` (zenoh only),
    # e.g. an aarch64 root under qemu (docker/check-arm64.sh); paths it is given stay this host's
    runtime_command: list[str] | None = None

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass
class GoalOutcome:
    index: int
    goal: tuple[float, float]
    outcome: str                      # reached | collision | timeout
    sim_time_s: float
    wall_time_s: float


@dataclass
class DemoResult:
    outcomes: list[GoalOutcome]
    mcap: str | None
    png: str | None
    wall_s: float
    runtime_alive: bool
    runtime_status: dict[str, Any] | None
    mock_status: dict[str, Any] | None

    @property
    def reached(self) -> int:
        return sum(o.outcome == "reached" for o in self.outcomes)

    def summary(self) -> dict[str, Any]:
        n = len(self.outcomes)
        times = [o.sim_time_s for o in self.outcomes if o.outcome == "reached"]
        return {
            "goals": n, "reached": self.reached,
            "collisions": sum(o.outcome == "collision" for o in self.outcomes),
            "timeouts": sum(o.outcome == "timeout" for o in self.outcomes),
            "mean_time_to_goal_sim_s": round(sum(times) / len(times), 2) if times else None,
            "wall_s": round(self.wall_s, 1), "mcap": self.mcap, "png": self.png,
            "runtime_alive": self.runtime_alive,
            "scan_to_cmd_ms": (self.mock_status or {}).get("scan_to_cmd_ms"),  # measured at the mock robot
        }


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def default_model() -> Path:
    """The shipped general model (issue 11): one policy for every stage, map and procedural world."""
    return REPO_ROOT / "models" / "general.onnx"


OUTPUTS = ("demo.mcap", "demo_trajectory.png", "demo_summary.json", "demo_config.json", "mock_robot.log",
           "runtime.log")  # what a demo run writes to its out_dir (the previous run's are removed first)


def check_model(model: Path) -> None:
    """ValueError naming the problem unless ``model`` loads as the runtime would load it."""
    from tb3nav.runtime.policy import OnnxPolicy, PolicyLoadError

    if not model.is_file():
        raise ValueError(f"--model {model}: no such file (the shipped one is {default_model()}; "
                         f"or train and export one: docs/training.md)")
    try:
        OnnxPolicy.load(str(model))
    except PolicyLoadError as exc:
        raise ValueError(f"--model {model}: refused by the runtime: {exc}") from None


def clear_outputs(out: Path) -> None:
    """Create ``out`` and remove the files a previous demo left there (only :data:`OUTPUTS`)."""
    out.mkdir(parents=True, exist_ok=True)
    for name in OUTPUTS:
        (out / name).unlink(missing_ok=True)


def map_demo_goals(map_yaml: str, n: int, seed: int, start: tuple[float, float, float] | None = None,
                   min_distance_m: float = 5.0, robot_radius_m: float = 0.105
                   ) -> tuple[tuple[float, float, float], list[tuple[float, float]]]:
    """(start pose, goals) on a Nav2 map, seeded: free cells (0.3 m clearance), each goal at least
    ``min_distance_m`` in a straight line from the previous position and reachable by the planner."""
    import numpy as np

    from tb3nav.runtime.global_planner import GridPlanner, PlannerConfig, PlanningError
    from tb3nav.sim.freespace import FreeSpaceSampler, WorldArrays
    from tb3nav.sim.nav2map import load_nav2_map, map_grid_of

    world = load_nav2_map(map_yaml)
    rng = np.random.default_rng(seed)
    free = FreeSpaceSampler(WorldArrays(world))
    planner = GridPlanner(map_grid_of(world), PlannerConfig(robot_radius_m=robot_radius_m))  # as tb3nav run --map
    if start is None:
        p = free.sample(rng, 1, 0.3, np.zeros(1))[0]
        start = (float(p[0]), float(p[1]), float(rng.uniform(-math.pi, math.pi)))
    else:
        clear = float(free.arrays.clearance([start[0]], [start[1]], 0.0)[0])
        if clear <= robot_radius_m:
            raise ValueError(f"--start {start[0]:g},{start[1]:g}: the robot (radius {robot_radius_m} m) would overlap "
                             f"an obstacle or the map's edge there ({clear:.2f} m clearance) in {map_yaml}; pick a "
                             f"free pose (white in the map image), or leave --start out for a seeded one")
    goals: list[tuple[float, float]] = []
    here = (start[0], start[1])
    for _ in range(200 * n):
        if len(goals) == n:
            break
        g = free.sample(rng, 1, 0.3, np.zeros(1))[0]
        if math.hypot(g[0] - here[0], g[1] - here[1]) < min_distance_m:
            continue
        try:
            planner.plan(here, (float(g[0]), float(g[1])))
        except PlanningError:
            continue
        here = (float(g[0]), float(g[1]))
        goals.append(here)
    if len(goals) < n:
        raise ValueError(f"map: found only {len(goals)} of {n} goals >= {min_distance_m} m apart that the planner can "
                         f"reach from the start ({start[0]:g}, {start[1]:g}) in {map_yaml}: fewer --goals, or another "
                         f"--start")
    return start, goals


def demo_goals(stage: int, n: int, seed: int) -> list[tuple[float, float]]:
    """A seeded sequence of goals by the world's ROBOTIS rule (free space, away from obstacles).

    Each goal is drawn as if the robot stood at the previous one (the rule rejects goals too
    close to the last); the first is the world's first goal ((0.6, 0) in stages 1-3).
    """
    from tb3nav.sim.batch_sim import BatchSim
    from tb3nav.sim.worlds import stage_world

    sim = BatchSim(stage_world(stage), 1, seed=seed)
    goals = [(float(sim.goal_x[0]), float(sim.goal_y[0]))]
    while len(goals) < n:
        sim.x[0], sim.y[0] = goals[-1]
        sim.new_goals([0])
        goals.append((float(sim.goal_x[0]), float(sim.goal_y[0])))
    return goals[:n]


class _Children:
    """Child processes that are always terminated (SIGTERM, then SIGKILL after 3 s)."""

    def __init__(self) -> None:
        self.procs: list[tuple[str, subprocess.Popen, Any]] = []

    def start(self, name: str, argv: list[str], log_path: Path, env: dict[str, str] | None = None) -> subprocess.Popen:
        log = open(log_path, "wb")
        env = dict(os.environ if env is None else env, PYTHONUNBUFFERED="1")
        p = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env=env)
        self.procs.append((name, p, log))
        return p

    def stop(self) -> None:
        for _, p, _ in self.procs:
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        end = time.monotonic() + 3.0
        for _, p, log in self.procs:
            try:
                p.wait(timeout=max(0.1, end - time.monotonic()))
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
            log.close()


def _tb3nav(*args: str) -> list[str]:
    return [sys.executable, "-m", "tb3nav", *args]


def _lockstep(cfg: DemoConfig) -> list[str]:
    return [] if cfg.lockstep_ms is None else ["--lockstep-ms", str(cfg.lockstep_ms)]


def _start_zenoh(cfg: DemoConfig, model: Path, out: Path, children: _Children, endpoint: str,
                 world_args: list[str], plan_args: list[str]) -> tuple[Any, Any]:
    """Mock robot (zenoh peer) and runtime (client) as children; the demo's own zenoh node."""
    from tb3nav.bridge.zenoh_node import ZenohNode
    from tb3nav.bridge.session import SessionConfig, open_session

    children.start("mock-robot", _tb3nav(
        "mock-robot", *world_args, "--listen", endpoint, "--rate-factor", str(cfg.rate_factor),
        "--seed", str(cfg.seed), "--lidar", cfg.lidar, "--flavour", cfg.flavour, "--cmd-vel", cfg.cmd_vel,
        "--namespace", cfg.namespace, *_lockstep(cfg)), out / "mock_robot.log")
    runtime_argv = [*cfg.runtime_command, "run"] if cfg.runtime_command else _tb3nav("run")
    runtime = children.start("runtime", [
        *runtime_argv, str(model), "--transport", "zenoh", "--use-sim-time", "--connect", endpoint, "--flavour", cfg.flavour,
        "--cmd-vel", cfg.cmd_vel, "--namespace", cfg.namespace,
        "--connect-wait", str(cfg.startup_timeout_wall_s), *plan_args, *cfg.runtime_args], out / "runtime.log")
    session = open_session(SessionConfig(mode="client", connect=[endpoint]), wait_s=cfg.startup_timeout_wall_s,
                           should_stop=lambda: any(p.poll() is not None for _, p, _ in children.procs))
    return ZenohNode(session, "tb3nav_demo", cfg.namespace, flavour=cfg.flavour, own_session=True), runtime


def _start_ros(cfg: DemoConfig, model: Path, out: Path, children: _Children, world_args: list[str],
               plan_args: list[str]) -> tuple[Any, Any]:
    """Mock robot and runtime as rclpy children on DDS; the demo's own rclpy node.

    Loopback-only Fast DDS profile; ROS_DOMAIN_ID from the environment, else a random one.
    """
    import random

    from tb3nav.bridge.ros_node import RosNode
    from tb3nav.runtime.dds import loopback_env

    domain = int(os.environ.get("ROS_DOMAIN_ID") or random.SystemRandom().randint(1, 100))
    env = loopback_env(domain)
    os.environ.update(env)  # this process's own participant: the same profile and domain
    ns = wire.normalize_namespace(cfg.namespace)
    children.start("mock-robot", _tb3nav(
        "mock-robot", "--transport", "ros", *world_args, "--rate-factor", str(cfg.rate_factor),
        "--seed", str(cfg.seed), "--lidar", cfg.lidar, "--cmd-vel", cfg.cmd_vel, "--namespace", ns, *_lockstep(cfg)),
        out / "mock_robot.log", env=env)
    runtime = children.start("runtime", _tb3nav(
        "run", str(model), "--transport", "ros", "--cmd-vel", cfg.cmd_vel, *plan_args, *cfg.runtime_args,
        "--ros-args", "-r", f"__ns:={ns}", "-p", "use_sim_time:=true"), out / "runtime.log", env=env)
    return RosNode("tb3nav_demo", ns, domain_id=domain), runtime


def run_demo(cfg: DemoConfig, say: Callable[[str], None] = print,
             stop: threading.Event | None = None) -> DemoResult:
    """Run the demo (see the module doc); raises ValueError for a missing model.

    ``stop``: when set (e.g. by a signal handler), the demo raises KeyboardInterrupt at its next
    check (every 50-100 ms wall), never inside a transport call, and stops the children.
    """
    if cfg.transport not in ("zenoh", "ros"):
        raise ValueError(f"transport: {cfg.transport!r} is not 'zenoh' or 'ros'")
    if cfg.runtime_command is not None and (cfg.transport != "zenoh" or not cfg.runtime_command):
        raise ValueError("runtime command: a non-empty command, with the zenoh transport only")
    model = Path(cfg.model) if cfg.model else default_model()
    check_model(model)
    t_start = time.monotonic()
    if cfg.map_yaml:
        start, goals = map_demo_goals(cfg.map_yaml, cfg.goals, cfg.seed, cfg.start, cfg.min_goal_distance_m)
        world_args = ["--map", str(cfg.map_yaml), "--start=" + ",".join(f"{v:.4f}" for v in start)]
        plan_args = ["--map", str(cfg.map_yaml)]
    else:
        goals = demo_goals(cfg.stage, cfg.goals, cfg.seed)
        world_args, plan_args = ["--stage", str(cfg.stage)], []
    out = Path(cfg.out_dir)
    clear_outputs(out)
    (out / "demo_config.json").write_text(json.dumps(cfg.to_dict(), indent=2))
    plans: list[Any] = []
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    children = _Children()
    recorder = None
    view = None
    node = None
    outcomes: list[GoalOutcome] = []
    mock_status: dict[str, Any] | None = None
    runtime_status: dict[str, Any] | None = None
    trajectory: list[tuple[float, float]] = []
    runtime_alive = False
    try:
        if cfg.transport == "ros":
            node, runtime = _start_ros(cfg, model, out, children, world_args, plan_args)
        else:
            node, runtime = _start_zenoh(cfg, model, out, children, endpoint, world_args, plan_args)
        if cfg.record:
            from tb3nav.bridge.mcap_recorder import McapRecorder

            recorder = McapRecorder(out / "demo.mcap")
        subs = {
            "scan": (codec.LASER_SCAN, wire.SENSOR_QOS, 1), "odom": (codec.ODOMETRY, wire.RELIABLE_QOS, 50),
            "cmd_vel": (codec.TWIST_STAMPED if cfg.cmd_vel == "stamped" else codec.TWIST, wire.RELIABLE_QOS, 50), "tb3nav/status": (codec.STRING, wire.RELIABLE_QOS, 50),
            "mock_robot/status": (codec.STRING, wire.RELIABLE_QOS, 50), "/clock": (codec.CLOCK, wire.TopicQos(False, 1), 1),
        }
        if cfg.map_yaml:
            subs["plan"] = (codec.PATH, wire.RELIABLE_QOS, 10)
        topics = {name: node.create_subscription(name, t, q, depth=d).topic for name, (t, q, d) in subs.items()}
        for name, qos in (("/tf", wire.TopicQos(reliable=True, depth=100)),
                          ("/tf_static", wire.TopicQos(reliable=True, depth=10, transient_local=True))):
            try:  # recorded only (RViz / Foxglove 3D place base_scan with them)
                topics[name] = node.create_subscription(name, codec.TF_MESSAGE, qos, depth=qos.depth).topic
            except ValueError as exc:  # rclpy without tf2_msgs
                say(f"demo: {name} not recorded ({exc})")
        goal_pub = node.create_publisher("goal_pose", codec.POSE_STAMPED, wire.RELIABLE_QOS)
        if cfg.view_port is not None:  # after the subscriptions: its channels exist before a client connects
            from tb3nav.bridge.live_view import LiveView

            types_ = {topics[name]: t for name, (t, _, _) in subs.items()}
            types_.update({topics[n]: codec.TF_MESSAGE for n in ("/tf", "/tf_static") if n in topics})
            types_[goal_pub.topic] = codec.POSE_STAMPED
            view = LiveView(cfg.view_port, topics=types_)
            say(f"demo: live view on {view.url} (Foxglove: Open connection -> Foxglove WebSocket; "
                f"layout docs/foxglove-layout.json)")
        sinks = [s for s in (recorder, view) if s is not None]  # each takes the CDR as it came

        events: list[dict[str, Any]] = []

        def pump(timeout: float) -> None:
            nonlocal mock_status, runtime_status
            for rec in node.poll(timeout):
                for sink in sinks:
                    sink.write_received(rec)
                if rec.topic == topics["mock_robot/status"]:
                    mock_status = json.loads(rec.msg.data)
                    events.extend(mock_status.get("events", []))
                elif rec.topic == topics["tb3nav/status"]:
                    runtime_status = json.loads(rec.msg.data)
                elif rec.topic == topics["odom"]:
                    p = rec.msg.pose.pose.position
                    trajectory.append((float(p.x), float(p.y)))
                elif rec.topic == topics.get("plan"):
                    from tb3nav.runtime.path_msgs import path_from_msg

                    plans.append(path_from_msg(rec.msg).points)

        def check_children() -> None:
            if stop is not None and stop.is_set():
                raise KeyboardInterrupt
            for name, p, _ in children.procs:
                if p.poll() is not None:
                    raise RuntimeError(f"{name} exited with code {p.returncode} (see {out / (name.replace('-', '_') + '.log')})")

        where = f"zenoh {endpoint}" if cfg.transport == "zenoh" else f"rclpy/DDS domain {node.domain_id} (loopback)"
        say(f"demo: {cfg.map_yaml or f'stage {cfg.stage}'}, {cfg.goals} goals, x{cfg.rate_factor} real time, model {model}, {where}")
        deadline = time.monotonic() + cfg.startup_timeout_wall_s
        while mock_status is None or runtime_status is None:
            check_children()
            if time.monotonic() > deadline:
                raise RuntimeError("mock robot / runtime did not come up in time")
            pump(0.1)
        say(f"demo: mock robot and runtime up after {time.monotonic() - t_start:.1f} s")

        for k, (gx, gy) in enumerate(goals):
            sent_wall = time.monotonic()
            acked_id = None
            goal_t0 = None
            outcome = None
            next_send = 0.0
            limit_s = cfg.goal_timeout_s
            if cfg.map_yaml:  # long paths: 3 x the straight-line time at 0.15 m/s, at least the configured
                prev = goals[k - 1] if k else (start[0], start[1])
                limit_s = max(limit_s, 3.0 * math.hypot(gx - prev[0], gy - prev[1]) / 0.15 + 30.0)
            wall_limit = sent_wall + limit_s / cfg.rate_factor * 3 + 10
            while outcome is None:
                check_children()
                now = time.monotonic()
                if acked_id is None and now >= next_send:
                    t_sim = mock_status["t"] if mock_status else 0.0
                    pose = builders.pose_stamped(gx, gy, t_sim, "odom")
                    cdr = goal_pub.publish(pose)
                    for sink in sinks:
                        sink.write(goal_pub.topic, codec.POSE_STAMPED, cdr)
                    next_send = now + 2.0
                pump(0.05)
                while events:
                    ev = events.pop(0)
                    if ev["type"] == "goal_set" and ev.get("goal") == [gx, gy]:
                        acked_id, goal_t0 = ev["goal_id"], ev["t"]
                    elif acked_id is not None and ev.get("goal_id") == acked_id:
                        if ev["type"] == "reached":
                            outcome = ("reached", float(ev["time_s"]))
                        elif ev["type"] == "collision":
                            outcome = ("collision", float(ev["t"]) - goal_t0)
                if outcome is None and acked_id is not None and mock_status is not None:
                    if mock_status["t"] - goal_t0 > limit_s:
                        outcome = ("timeout", float(mock_status["t"]) - goal_t0)
                if outcome is None and time.monotonic() > wall_limit:
                    outcome = ("timeout", float("nan"))
            res = GoalOutcome(k, (gx, gy), outcome[0], outcome[1], time.monotonic() - sent_wall)
            outcomes.append(res)
            say(f"goal {k + 1}/{len(goals)} ({gx:+.2f}, {gy:+.2f}): {res.outcome} in {res.sim_time_s:.1f} s sim "
                f"({res.wall_time_s:.1f} s wall)")
        runtime_alive = runtime.poll() is None
        pump(0.2)
    finally:
        children.stop()  # first: the robot processes stop even if closing the session hangs
        if node is not None:
            node.close()
        if recorder is not None:
            recorder.close()
        if view is not None:
            view.close()
    png = None
    if cfg.png and trajectory:
        png = str(out / "demo_trajectory.png")
        _draw(cfg.stage, trajectory, goals, outcomes, png, cfg.map_yaml, plans)
    result = DemoResult(outcomes, str(out / "demo.mcap") if recorder is not None else None, png,
                        time.monotonic() - t_start, runtime_alive, runtime_status, mock_status)
    (out / "demo_summary.json").write_text(json.dumps({
        "summary": result.summary(), "config": cfg.to_dict(),
        "outcomes": [asdict(o) for o in outcomes]}, indent=2, default=_json_default))
    return result


def _json_default(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return str(v)


def _draw(stage: int, trajectory: list[tuple[float, float]], goals: list[tuple[float, float]],
          outcomes: list[GoalOutcome], path: str, map_yaml: str | None = None, plans: list | None = None) -> None:
    """The trajectory over the world: start marker, goals numbered in the order sent (coloured by
    outcome), planned paths dashed, and a legend."""
    import numpy as np
    from matplotlib.lines import Line2D

    from tb3nav.sim.render import render
    from tb3nav.sim.nav2map import load_nav2_map
    from tb3nav.sim.worlds import stage_world

    n_ok = sum(o.outcome == "reached" for o in outcomes)
    world = load_nav2_map(map_yaml) if map_yaml else stage_world(stage)
    where = f"map {Path(map_yaml).stem}" if map_yaml else f"stage {stage}"
    traj = np.asarray(trajectory)
    fig = render(world, None, trajectory=traj, goal=np.asarray(goals),
                 title=f"tb3nav demo: {where}, {n_ok}/{len(outcomes)} goals reached")
    ax = fig.axes[0]
    for p in plans or []:
        ax.plot(p[:, 0], p[:, 1], ls="--", color="tab:orange", lw=0.8, zorder=3)
    ax.plot(traj[0, 0], traj[0, 1], marker="o", ms=9, mfc="white", mec="black", mew=1.5, zorder=7)
    colours = {"reached": "tab:green", "collision": "tab:red", "timeout": "tab:gray"}
    for k, (gx, gy) in enumerate(goals):
        outcome = outcomes[k].outcome if k < len(outcomes) else "not sent"
        ax.annotate(str(k + 1), (gx, gy), xytext=(6, 6), textcoords="offset points", fontsize=10, weight="bold",
                    color=colours.get(outcome, "black"), zorder=8)
    handles = [Line2D([], [], marker="o", ls="", mfc="white", mec="black", label="start"),
               Line2D([], [], color="tab:blue", lw=1.2, label="driven (odom)"),
               Line2D([], [], marker="*", ls="", color="tab:green", ms=10, label="goal N (in order sent)")]
    handles += [Line2D([], [], marker="$1$", ls="", color=c, label=f"number colour: {o}")
                for o, c in colours.items() if any(x.outcome == o for x in outcomes)]
    if plans:
        handles.append(Line2D([], [], ls="--", color="tab:orange", label="planned path"))
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    fig.savefig(path, bbox_inches="tight")
    import matplotlib.pyplot as plt

    plt.close(fig)
