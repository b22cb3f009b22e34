"""`transport=rclpy`: the runtime as a ROS 2 lifecycle node (rclpy), one per process, shared by the
`ros2:` source and robot.

* It is named `gazemimic` (`--ros-args -r __node:=NAME` renames it, `-r __ns:=/NS` puts it in a
  namespace), so `ros2 node list` shows it and its topics carry it in `ros2 topic info -v`.
* Its settings are ROS parameters: `perception.<key>` and `robot.<key>` for each key of the
  `--perception ros2:` and `--robot ros2:` specs (docs/ros2.md). The spec gives the defaults; `--ros-args
  -p robot.limit:=90.0` or `--ros-args --params-file gazemimic.yaml` overrides them. Each value goes
  through the spec's own checks (the one range table), at start-up and on every `ros2 param set`: a
  bad value is refused with the reason, and nothing changes. What `spec.PERCEPTION_LIVE` and
  `ROBOT_LIVE` name (frames, timeouts, fields of view) applies from the next step; the rest is read-only
  once the node runs (topics, types: its endpoints are made once; the joints' limits).
* The lifecycle (`ros2 lifecycle set /gazemimic ...`): it configures and activates itself at start-up
  (`autostart`, a read-only parameter, true unless `-p autostart:=false`). Inactive, it sends no head
  command, Gaze or markers (the head stays where it is; perception and the model go on, so that the
  window is full when it is activated again); on activation it takes up the head from `/joint_states`.
  `shutdown` ends the run as SIGTERM does: the head eases back ahead.
* An executor thread of its own spins the node: subscriptions fill bounded queues that the loop's
  step takes from (`take`), so a busy `/tf` is read whole between two steps.

rclpy's signal handlers are not installed: the runtime's own SIGINT/SIGTERM handling ends the loop and
brings the head back.
"""

from __future__ import annotations

import collections
import importlib
import logging
import threading
from collections.abc import Callable
from types import SimpleNamespace
from typing import Any

import rclpy
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.executors import SingleThreadedExecutor
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from gazemimic.errors import GazemimicError

log = logging.getLogger("gazemimic.ros2")

NODE_NAME = "gazemimic"
SPIN_TIMEOUT_S = 0.05

_lock = threading.Lock()
_nodes: dict[int, list] = {}  # domain -> [RclpyTransport, users]


# the ROS message classes the source and robot use: (package, names); naoqi_bridge_msgs only where installed
MESSAGES = (
    ("builtin_interfaces", ("Duration", "Time")),
    ("diagnostic_msgs", ("DiagnosticArray", "DiagnosticStatus", "KeyValue")),
    ("geometry_msgs", ("Point", "Pose", "Quaternion", "Vector3")),
    ("hri_msgs", ("Gaze", "IdsList", "Skeleton2D")),
    ("sensor_msgs", ("JointState",)),
    ("std_msgs", ("Bool", "ColorRGBA", "Float64MultiArray", "Header", "String")),
    ("tf2_msgs", ("TFMessage",)),
    ("trajectory_msgs", ("JointTrajectory", "JointTrajectoryPoint")),
    ("visualization_msgs", ("Marker", "MarkerArray")),
)
OPTIONAL_MESSAGES = (("naoqi_bridge_msgs", ("JointAnglesWithSpeed",)),)  # type=joint_angles needs it


def _messages() -> SimpleNamespace:
    found: dict[str, Any] = {"level": lambda value: bytes([value])}  # a `byte` field is bytes in rclpy
    for optional, packages in ((False, MESSAGES), (True, OPTIONAL_MESSAGES)):
        for package, names in packages:
            try:
                module = importlib.import_module(f"{package}.msg")
            except ImportError:
                if not optional:
                    raise
                module = None
            found.update({name: getattr(module, name, None) for name in names})
    return SimpleNamespace(**found)


def _qos(depth: int, latched: bool = False, reliable: bool = False) -> QoSProfile:
    if latched:  # /tf_static and latched ids: what was published before we joined
        return QoSProfile(
            depth=depth,
            history=HistoryPolicy.KEEP_LAST,
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL,
        )
    return QoSProfile(
        depth=depth,
        history=HistoryPolicy.KEEP_LAST,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.VOLATILE,
    )


class _Reader:
    """A subscription into a queue of `depth` (the oldest go first when the loop falls behind)."""

    def __init__(self, node: LifecycleNode, topic: str, kind: type, depth: int, latched: bool):
        self._node = node
        self._queue: collections.deque = collections.deque(maxlen=depth)
        self._sub: Any = node.create_subscription(kind, topic, self._on_message, _qos(depth, latched))

    def _on_message(self, msg: Any) -> None:
        self._queue.append(msg)

    def take(self, n: int) -> list:
        if self._sub is None:
            raise AttributeError("reader closed")
        out: list = []
        while self._queue and len(out) < n:
            out.append(self._queue.popleft())
        return out

    def close(self) -> None:
        if self._sub is not None:
            self._node.destroy_subscription(self._sub)
            self._sub = None


class _Writer:
    def __init__(self, node: LifecycleNode, topic: str, kind: type, depth: int):
        self._node = node
        self._pub: Any = node.create_publisher(kind, topic, _qos(depth, reliable=True))

    def write(self, msg: Any) -> None:
        if self._pub is not None:
            self._pub.publish(msg)

    def subscribers(self) -> int:
        return 0 if self._pub is None else self._pub.get_subscription_count()

    def flush(self, timeout_s: float) -> None:
        from rclpy.duration import Duration

        if self._pub is not None and hasattr(self._pub, "wait_for_all_acked"):
            self._pub.wait_for_all_acked(Duration(seconds=timeout_s))

    def close(self) -> None:
        if self._pub is not None:
            self._node.destroy_publisher(self._pub)
            self._pub = None


class GazemimicNode(LifecycleNode):
    def __init__(self, context: rclpy.Context):
        super().__init__(NODE_NAME, context=context)
        self.active = threading.Event()
        self.activated: list[Callable[[], None]] = []
        self.shut_down: list[Callable[[], None]] = []

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.active.set()
        for callback in self.activated:
            callback()
        log.info("ros2: %s active: head commands on", self.get_fully_qualified_name())
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.active.clear()
        log.info("ros2: %s inactive: no head commands until it is activated", self.get_fully_qualified_name())
        return TransitionCallbackReturn.SUCCESS

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.active.clear()
        log.info("ros2: %s shut down: stopping", self.get_fully_qualified_name())
        for callback in self.shut_down:
            callback()
        return TransitionCallbackReturn.SUCCESS


class RclpyTransport:
    """`transport.Transport` as one lifecycle node; see the module's text."""

    name = "rclpy"

    def __init__(self, domain: int, ros_args: tuple[str, ...]):
        self.domain = domain
        self.context = rclpy.Context()
        try:
            rclpy.init(
                args=["gazemimic", "--ros-args", *ros_args] if ros_args else None,
                context=self.context,
                domain_id=domain,
                signal_handler_options=SignalHandlerOptions.NO,
            )
        except Exception as exc:  # noqa: BLE001 - rclpy's own errors (a bad --ros-args)
            raise GazemimicError(f"ros2: rclpy could not start: {exc}") from None
        try:
            self.messages = _messages()
        except ImportError as exc:
            self.context.try_shutdown()
            raise GazemimicError(
                f"ros2: transport=rclpy needs the ROS message packages hri_msgs, tf2_msgs, ... ({exc}): "
                "install them in the ROS installation (e.g. ros-<distro>-hri-msgs), or use transport=cyclonedds"
            ) from None
        self.node = GazemimicNode(self.context)
        autostart = self.node.declare_parameter(
            "autostart",
            True,
            ParameterDescriptor(read_only=True, description="configure and activate at start-up"),
        ).value
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, name="gazemimic-rclpy", daemon=True)
        self._thread.start()
        if autostart is not False:
            self.node.trigger_configure()
            self.node.trigger_activate()
        log.info(
            "ros2: node %s (rclpy, %s, domain %d)%s",
            self.node.get_fully_qualified_name(),
            rclpy.get_rmw_implementation_identifier(),
            domain,
            "" if autostart is not False else ": unconfigured until `ros2 lifecycle set ... configure`",
        )

    def _spin(self) -> None:
        while not self._stop.is_set() and self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=SPIN_TIMEOUT_S)
            except Exception as exc:  # noqa: BLE001 - a context shut down under us, or a callback's bug
                if self._stop.is_set() or not self.context.ok():
                    return
                log.warning("ros2: executor: %s", exc)

    def reader(self, topic: str, kind: type, depth: int, *, latched: bool = False, cached: bool = True) -> _Reader:
        return _Reader(self.node, topic, kind, depth, latched)

    def writer(self, topic: str, kind: type, depth: int = 10) -> _Writer:
        return _Writer(self.node, topic, kind, depth)

    def type_name(self, kind: type) -> str:
        return f"{kind.__module__.split('.')[0]}/msg/{kind.__name__}"

    def now(self) -> float:
        """The node's ROS time: the wall clock, or /clock with `-p use_sim_time:=true` (a rosbag replay);
        0 until a simulated clock has ticked."""
        return self.node.get_clock().now().nanoseconds * 1e-9

    def endpoint_types(self, topic: str) -> set[str]:
        infos = [*self.node.get_publishers_info_by_topic(topic), *self.node.get_subscriptions_info_by_topic(topic)]
        return {info.topic_type for info in infos}

    def parameters(
        self, prefix: str, values: dict[str, Any], live: set[str], on_change: Callable[[dict[str, str]], str | None]
    ) -> dict[str, str]:
        """Declare `prefix.<key>` for each of `values` (the spec's, as defaults; --ros-args overrides them);
        the keys not in `live` read-only. Returns the values in force. A later `ros2 param set` of these
        goes to `on_change` with every key's value: its error text refuses it, None takes it."""
        node = self.node
        for key, value in values.items():
            node.declare_parameter(
                f"{prefix}.{key}",
                value,
                ParameterDescriptor(
                    dynamic_typing=True,
                    read_only=key not in live,
                    description=f"--{prefix} ros2:{key}= (docs/ros2.md)",
                ),
            )
        current = {key: _text(node.get_parameter(f"{prefix}.{key}").value) for key in values}
        overrides = getattr(node, "_parameter_overrides", {})  # what --ros-args -p / --params-file gave
        for name in sorted(n for n in overrides if n.startswith(prefix + ".") and n[len(prefix) + 1 :] not in values):
            known = ", ".join(values)
            log.warning("ros2: %s is not a parameter of this node (ignored); %s.* are: %s", name, prefix, known)

        def check(params) -> SetParametersResult:
            mine = {p.name[len(prefix) + 1 :]: p.value for p in params if p.name.startswith(prefix + ".")}
            if not mine:
                return SetParametersResult(successful=True)
            proposed = {**current, **{k: _text(v) for k, v in mine.items()}}
            error = on_change(proposed)
            if error:
                log.warning("ros2: refused %s: %s", ", ".join(f"{prefix}.{k}" for k in mine), error)
                return SetParametersResult(successful=False, reason=error)
            current.update(proposed)
            log.info("ros2: %s", ", ".join(f"{prefix}.{k} = {proposed[k]}" for k in mine))
            return SetParametersResult(successful=True)

        node.add_on_set_parameters_callback(check)
        return dict(current)

    def active(self) -> bool:
        return self.node.active.is_set()

    def on_activate(self, callback: Callable[[], None]) -> None:
        self.node.activated.append(callback)

    def on_shutdown(self, callback: Callable[[], None]) -> None:
        self.node.shut_down.append(callback)

    def release(self) -> None:
        with _lock:
            entry = _nodes.get(self.domain)
            if entry is None or entry[0] is not self:
                return
            entry[1] -= 1
            if entry[1] > 0:
                return
            del _nodes[self.domain]
        self._stop.set()
        self._thread.join(timeout=2.0)
        try:
            self.executor.shutdown(timeout_sec=1.0)
            self.node.destroy_node()
        finally:
            self.context.try_shutdown()


def _text(value: Any) -> str:
    """A parameter's value as the spec's KEY=VALUE text (a ROS double 90.0 or an integer 90 alike)."""
    if isinstance(value, bool):
        return str(value).lower()
    return "" if value is None else str(value)


def acquire(domain: int, ros_args: tuple[str, ...] = ()) -> RclpyTransport:
    with _lock:
        entry = _nodes.get(domain)
        if entry is None:
            entry = _nodes[domain] = [RclpyTransport(domain, ros_args), 0]
        entry[1] += 1
        return entry[0]
