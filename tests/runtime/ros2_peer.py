"""The ROS side of the ROS 2 tests, in its own process: a ROS4HRI perception stack (tracked bodies,
/tf + /tf_static, voices and their is_speaking flags, persons and their latched body/voice ids) that
publishes a scripted scene, and a head controller that records every head command it receives.

    python ros2_peer.py rclpy|cyclone SCRIPT.json OUT.json    # prints "ready", then waits for a line on
                                                              # stdin (or EOF) to start the script's clock

`rclpy`: a real rclpy node (ROS 2 Kilted from the ros-* wheels, Fast DDS), run in the cached venv of
ros2_env.py. `cyclone`: the same over Cyclone DDS with gazemimic's own IDL types (the project venv).
Bounded: it runs for the script's `duration_s` and stops. The script (JSON):

    {"duration_s": 14, "rate_hz": 10, "robot": "joint_angles" | "joint_state", "topic": "/joint_angles",
     "bodies": {"anna": [x, y, z], ...}          # positions in the camera frame (REP-103)
     "appears": {"cleo": s, ...},                 # a body tracked only from then on (walks in)
     "speaking": [[t0, t1, "ben"], ...],          # voice "ben" speaks from t0 to t1 (s)
     "persons": {"p1": {"body": "ben", "voice": "v7", "until": s}, ...},   # REP-155 persons: body_id and
                                                  # voice_id latched (published once, before the runtime
                                                  # joins), in /humans/persons/tracked until `until`
     "heads": {"ben": [x, y, z]}, "voice_frames": {"v9": [x, y, z]},   # head_<id>, voice_<id> TF frames
     "object_frames": {"door": [x, y, z]},       # object_<id> TF frames (--perception ros2:objects=tf)
     "stimuli": [[t0, t1, "door", "open"], ...],   # /gazemimic/stimuli on (each step) from t0, off at t1
     "stop_at": null | s,                         # everything stops publishing then (a vanishing stack)
     "nan_body": null | "id", "missing_tf": [...], "extra_ids": 0,   # faults
     "flood": null | {"from": s, "to": s, "burst": n},
     "tf_after": 0,                               # /tf messages of other frames after each scene's (a busy tree)
     "skeletons": {"ben": [t0, "arms_crossed"]},  # rclpy: hri_msgs/Skeleton2D of that pose from t0 on
     "sim_clock": null | s,                       # rclpy: /clock from s on (a rosbag replay), the stamps on it
     "calls": [[t, "nodes"], [t, "get", [NAME, ...]], [t, "set", {NAME: VALUE}],   # rclpy only: what a user
               [t, "lifecycle", "deactivate" | "activate" | "shutdown"], [t, "state"]]}   # does with ros2 CLI
                                                  # to the runtime's node (/gazemimic); each call's answer
                                                  # lands in the output's "calls"
"""

from __future__ import annotations

import json
import math
import sys
import time

CAMERA = ("base_link", "head_camera", (0.05, 0.0, 0.45))


def main() -> int:
    backend, script_path, out_path = sys.argv[1:4]
    script = json.loads(open(script_path).read())
    peer = (RclpyPeer if backend == "rclpy" else CyclonePeer)(script)
    received: list = []
    rate = script.get("rate_hz", 10)
    k = 0
    matched_at = None
    published = flooded = tf_noise = 0
    print("ready", flush=True)
    # The script's clock starts when the runtime is up: ros2_run.py writes a line once the robot's first
    # step is logged (EOF starts it at once). A robot that starts late under load then still meets the
    # whole script, instead of its first seconds passing before it looks (#28 §2).
    sys.stdin.readline()
    start = time.monotonic()
    start_wall = time.time()  # the script's 0 on the wall clock, which the robot's log also carries
    peer.start = start
    try:
        while True:
            t = time.monotonic() - start
            if t >= script["duration_s"]:
                break
            stop_at = script.get("stop_at")
            if stop_at is None or t < stop_at:
                peer.publish_scene(t, k)
                published += 1
                for j in range(script.get("tf_after", 0)):
                    peer.publish_noise_tf(j)
                    tf_noise += 1
                flood = script.get("flood")
                if flood and flood["from"] <= t < flood["to"]:
                    for _ in range(flood["burst"]):
                        peer.publish_scene(t, k, flood=True)
                        flooded += 1
            if script.get("calls"):
                peer.call(t)
            for msg in peer.received():
                received.append([time.monotonic() - start, *msg])
            if matched_at is None and received:
                matched_at = t
            k += 1
            time.sleep(max(0.0, start + k / rate - time.monotonic()))
        end = time.monotonic() + 3.0  # the runtime's closing commands (head ahead) still come in
        while time.monotonic() < end:
            for msg in peer.received():
                received.append([time.monotonic() - start, *msg])
            time.sleep(0.02)
    finally:
        open(out_path, "w").write(
            json.dumps(
                {
                    "received": received,
                    "backend": backend,
                    "published": published,
                    "flooded": flooded,
                    "tf_noise": tf_noise,
                    "start_wall": start_wall,
                    **peer.info(),
                }
            )
        )
        peer.close()
    return 0


def stimuli(script, t, sent_off: set) -> list[str]:
    """The /gazemimic/stimuli messages (JSON) of this step."""
    out = []
    for i, (t0, t1, entity, stimulus) in enumerate(script.get("stimuli", [])):
        if t0 <= t < t1:
            out.append(json.dumps({"entity": entity, "stimulus": stimulus, "on": True}))
        elif t >= t1 and i not in sent_off:
            sent_off.add(i)
            out.append(json.dumps({"entity": entity, "stimulus": stimulus, "on": False}))
    return out


def voice_ids(script) -> list[str]:
    """Every voice of the script: one per body (the id-equals-body-id convention), the persons' and
    the speakers'; each gets an is_speaking publisher and is in /humans/voices/tracked."""
    persons = script.get("persons", {}).values()
    return list(
        dict.fromkeys(
            [
                *script["bodies"],
                *(p["voice"] for p in persons if p.get("voice")),
                *(who for _t0, _t1, who in script.get("speaking", [])),
            ]
        )
    )


def persons_tracked(script, t) -> list[str]:
    return [p for p, d in script.get("persons", {}).items() if t < d.get("until", math.inf)]


def person_ids(script):
    """(person, "body_id" | "voice_id", id) of every association, published once (latched)."""
    for person, d in script.get("persons", {}).items():
        for field, key in (("body_id", "body"), ("voice_id", "voice")):
            if key in d:
                yield person, field, d[key]


def frames(script, pos) -> list:
    """(child frame, position in the camera frame or None for NaN) of this step's /tf."""
    out = [(f"body_{i}", p) for i, p in pos.items()]
    out += [(f"head_{i}", tuple(p)) for i, p in script.get("heads", {}).items() if i in pos]
    out += [(f"voice_{i}", tuple(p)) for i, p in script.get("voice_frames", {}).items()]
    out += [(f"object_{i}", tuple(p)) for i, p in script.get("object_frames", {}).items()]
    return out


def scene(script, t):
    """(tracked ids, {id: (x, y, z) or None for NaN}, speaking ids)"""
    appears = script.get("appears", {})
    bodies = {i: p for i, p in script["bodies"].items() if t >= appears.get(i, 0.0)}
    ids = list(bodies) + [f"x{i:04d}" for i in range(script.get("extra_ids", 0))]
    pos = {}
    for i, p in bodies.items():
        if i in script.get("missing_tf", []):
            continue
        pos[i] = None if i == script.get("nan_body") else tuple(p)
    for i, (t0, t1, end) in script.get("walks", {}).items():  # a straight walk from the body's place to `end`
        if pos.get(i) is not None:
            a = min(1.0, max(0.0, (t - t0) / (t1 - t0)))
            pos[i] = tuple(s + a * (e - s) for s, e in zip(bodies[i], end))
    if t >= script.get("tf_stop_at", math.inf):  # the tracker lists its ids on, TF has stopped
        pos = {}
    speaking = {who for t0, t1, who in script.get("speaking", []) if t0 <= t < t1}
    return ids, pos, speaking


class RclpyPeer:
    def __init__(self, script):
        import rclpy
        from geometry_msgs.msg import TransformStamped
        from hri_msgs.msg import IdsList
        from naoqi_bridge_msgs.msg import JointAnglesWithSpeed
        from rclpy.qos import DurabilityPolicy, QoSProfile
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Bool, String
        from tf2_msgs.msg import TFMessage

        self.script = script
        self.m = dict(IdsList=IdsList, TransformStamped=TransformStamped, TFMessage=TFMessage, Bool=Bool, String=String)
        self.off: set = set()
        rclpy.init()
        self.rclpy = rclpy
        self.node = rclpy.create_node("gazemimic_test_hri_stack")
        self.tracked = self.node.create_publisher(IdsList, "/humans/bodies/tracked", 10)
        self.voices = self.node.create_publisher(IdsList, "/humans/voices/tracked", 10)
        self.tf = self.node.create_publisher(TFMessage, "/tf", 100)
        static_qos = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.tf_static = self.node.create_publisher(TFMessage, "/tf_static", static_qos)
        self.speaking = {
            i: self.node.create_publisher(Bool, f"/humans/voices/{i}/is_speaking", 10) for i in voice_ids(script)
        }
        self.persons = self.node.create_publisher(IdsList, "/humans/persons/tracked", 10)
        self.person_ids = []  # kept: a latched value lives as long as its publisher
        for person, field, value in person_ids(script):
            pub = self.node.create_publisher(String, f"/humans/persons/{person}/{field}", static_qos)
            pub.publish(String(data=value))
            self.person_ids.append(pub)
        self.stimuli = self.node.create_publisher(String, "/gazemimic/stimuli", 10)
        self.sim_now = None
        self.clock = None
        if script.get("sim_clock") is not None:
            from rosgraph_msgs.msg import Clock

            self.clock = self.node.create_publisher(Clock, "/clock", 10)  # as ros2 bag play --clock
        self.skeletons = {}
        if script.get("skeletons"):
            from hri_msgs.msg import Skeleton2D

            self.m["Skeleton2D"] = Skeleton2D
            for i in script["skeletons"]:
                self.skeletons[i] = self.node.create_publisher(Skeleton2D, f"/humans/bodies/{i}/skeleton2d", 10)
        self.inbox: list = []
        robot = script.get("robot", "joint_angles")
        if robot == "joint_angles":
            self.node.create_subscription(
                JointAnglesWithSpeed, script.get("topic", "/joint_angles"), self._on_angles, 10
            )
        elif robot == "joint_trajectory":  # a stand-in joint_trajectory_controller's subscription
            from trajectory_msgs.msg import JointTrajectory

            self.node.create_subscription(JointTrajectory, script["topic"], self._on_trajectory, 10)
        elif robot == "float64_array":  # a forward_command_controller's ~/commands
            from std_msgs.msg import Float64MultiArray

            self.node.create_subscription(Float64MultiArray, script["topic"], self._on_array, 10)
        else:
            self.node.create_subscription(JointState, script["topic"], self._on_state, 10)
        self.tf_static.publish(TFMessage(transforms=[self._ts(CAMERA[0], CAMERA[1], CAMERA[2])]))
        self.diagnostics: list = []  # diagnostic_msgs/DiagnosticArray from the robot: [t, level, message, values]
        from diagnostic_msgs.msg import DiagnosticArray

        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, 10)
        self.markers: list = []  # visualization_msgs/MarkerArray from the robot: [[type, text, red, length], ...]
        from visualization_msgs.msg import MarkerArray

        self.node.create_subscription(MarkerArray, "/gazemimic/markers", self._on_markers, 10)
        self.start = time.monotonic()
        self.pending = list(enumerate(script.get("calls", [])))  # (index, call) not yet sent
        self.futures: list = []  # (index, sent at, kind, future)
        self.answers: list = []  # [index, sent at, answered at, kind, answer]
        self.clients: dict = {}
        self.gazes: list = []  # hri_msgs/Gaze from the robot: whom it looks at
        try:
            from hri_msgs.msg import Gaze
        except ImportError:
            pass
        else:
            self.node.create_subscription(Gaze, "/humans/interactions/gazing", self._on_gaze, 10)

    def _client(self, kind, name):
        if name not in self.clients:
            self.clients[name] = self.node.create_client(kind, name)
        return self.clients[name]

    def call(self, t):
        """Send the script's calls that are due (each once its service is discovered), as `ros2 node list`,
        `ros2 param get/set` and `ros2 lifecycle set/get` do."""
        from lifecycle_msgs.msg import Transition
        from lifecycle_msgs.srv import ChangeState, GetState
        from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
        from rcl_interfaces.srv import GetParameters, SetParameters

        node = "/gazemimic"
        for item in list(self.pending):
            index, (t0, kind, *arg) = item
            if t < t0:
                continue
            if kind == "nodes":  # asked again each step until the runtime's node is discovered, for 15 s
                names = [ns.rstrip("/") + "/" + n for n, ns in self.node.get_node_names_and_namespaces()]
                if "/gazemimic" not in names and t < t0 + 15.0:
                    continue
                self.answers.append([index, t, t, kind, sorted(names)])
                self.pending.remove(item)
                continue
            if kind == "get":
                client, req = self._client(GetParameters, f"{node}/get_parameters"), GetParameters.Request(names=arg[0])
            elif kind == "set":
                params = []
                for name, value in arg[0].items():
                    v = ParameterValue()
                    if isinstance(value, float):
                        v.type, v.double_value = ParameterType.PARAMETER_DOUBLE, value
                    else:
                        v.type, v.string_value = ParameterType.PARAMETER_STRING, str(value)
                    params.append(Parameter(name=name, value=v))
                req = SetParameters.Request(parameters=params)
                client = self._client(SetParameters, f"{node}/set_parameters")
            elif kind == "lifecycle":
                ids = {"activate": Transition.TRANSITION_ACTIVATE, "deactivate": Transition.TRANSITION_DEACTIVATE,
                       "shutdown": Transition.TRANSITION_ACTIVE_SHUTDOWN}  # fmt: skip
                client, req = self._client(ChangeState, f"{node}/change_state"), ChangeState.Request()
                req.transition.id = ids[arg[0]]
            else:  # state
                client, req = self._client(GetState, f"{node}/get_state"), GetState.Request()
            if not client.service_is_ready():
                continue
            self.futures.append((index, t, kind, client.call_async(req)))
            self.pending.remove(item)

    def _answers(self):
        for entry in list(self.futures):
            index, sent, kind, future = entry
            if not future.done():
                continue
            self.futures.remove(entry)
            res = future.result()
            if kind == "get":
                answer = [v.double_value if v.type == 3 else v.integer_value if v.type == 2 else v.string_value
                          for v in res.values]  # fmt: skip
            elif kind == "set":
                answer = [[r.successful, r.reason] for r in res.results]
            elif kind == "lifecycle":
                answer = bool(res.success)
            else:
                answer = res.current_state.label
            self.answers.append([index, sent, time.monotonic() - self.start, kind, answer])

    def _on_diagnostics(self, msg):
        for st in msg.status:
            level = st.level if isinstance(st.level, int) else int.from_bytes(st.level, "little")
            values = {kv.key: kv.value for kv in st.values}
            self.diagnostics.append([time.monotonic(), level, st.name, st.message, values])

    def _on_markers(self, msg):
        self.markers.append(
            [[m.type, m.text, round(m.color.r, 2), round(m.scale.x, 3), m.header.frame_id] for m in msg.markers]
        )

    def _on_gaze(self, msg):
        self.gazes.append([msg.sender, msg.receiver])

    def _on_angles(self, msg):
        self.inbox.append(
            [
                "JointAnglesWithSpeed",
                list(msg.joint_names),
                [float(a) for a in msg.joint_angles],
                float(msg.speed),
                int(msg.relative),
            ]
        )

    def _on_trajectory(self, msg):
        (point,) = msg.points
        reach = point.time_from_start.sec + point.time_from_start.nanosec * 1e-9
        stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        self.inbox.append(["JointTrajectory", list(msg.joint_names), [float(a) for a in point.positions], reach, stamp])

    def _on_array(self, msg):
        self.inbox.append(["Float64MultiArray", [], [float(a) for a in msg.data], 0.0, 0])

    def _on_state(self, msg):
        self.inbox.append(
            ["JointState", list(msg.name), [float(a) for a in msg.position], [float(v) for v in msg.velocity], 0]
        )

    def _stamp(self):
        if self.sim_now is None:
            return self.node.get_clock().now().to_msg()
        from builtin_interfaces.msg import Time

        return Time(sec=int(self.sim_now), nanosec=int((self.sim_now % 1.0) * 1e9))

    def _ts(self, parent, child, p):
        ts = self.m["TransformStamped"]()
        ts.header.stamp = self._stamp()
        offset = self.script.get("tf_stamp_offsets", {}).get(child)  # a sender whose stamps are off
        if offset:
            stamp = ts.header.stamp.sec + ts.header.stamp.nanosec * 1e-9 + offset
            ts.header.stamp.sec, ts.header.stamp.nanosec = int(stamp), int((stamp - int(stamp)) * 1e9)
        ts.header.frame_id, ts.child_frame_id = parent, child
        ts.transform.translation.x, ts.transform.translation.y, ts.transform.translation.z = (float(v) for v in p)
        ts.transform.rotation.w = 1.0
        return ts

    def publish_scene(self, t, k, flood=False):
        ids, pos, speaking = scene(self.script, t)
        m = self.m
        if self.clock is not None and not flood:  # simulated time: /clock first, then what is stamped on it
            from rosgraph_msgs.msg import Clock

            self.sim_now = self.script["sim_clock"] + t
            self.clock.publish(Clock(clock=self._stamp()))
        self.tracked.publish(m["IdsList"](ids=ids))
        self.tf.publish(
            m["TFMessage"](
                transforms=[
                    self._ts(CAMERA[1], child, p if p else (math.nan,) * 3) for child, p in frames(self.script, pos)
                ]
            )
        )
        if not flood:
            self.voices.publish(m["IdsList"](ids=voice_ids(self.script)))
            self.persons.publish(m["IdsList"](ids=persons_tracked(self.script, t)))
            for i, pub in self.speaking.items():
                pub.publish(m["Bool"](data=i in speaking))
            for data in stimuli(self.script, t, self.off):
                self.stimuli.publish(m["String"](data=data))
            for i, pub in self.skeletons.items():
                t0, pose = self.script["skeletons"][i]
                if t >= t0 and i in ids:
                    pub.publish(self._skeleton(pose))

    def _skeleton(self, pose):
        """A Skeleton2D (normalised image coordinates, x right, y down; OpenPose COCO order) in `pose`."""
        from hri_msgs.msg import NormalizedPointOfInterest2D as P

        points = {1: (0.5, 0.4), 8: (0.47, 0.7), 11: (0.53, 0.7)}  # neck, hips
        points.update({2: (0.45, 0.42), 5: (0.55, 0.42)})  # shoulders (right, left)
        if pose == "arms_crossed":  # each hand at the other arm's elbow, in front of the chest
            points.update({3: (0.43, 0.55), 6: (0.57, 0.55), 4: (0.57, 0.55), 7: (0.43, 0.55)})
        else:  # hanging arms
            points.update({3: (0.44, 0.55), 6: (0.56, 0.55), 4: (0.44, 0.68), 7: (0.56, 0.68)})
        msg = self.m["Skeleton2D"]()
        msg.header.stamp = self.node.get_clock().now().to_msg()
        msg.skeleton = [P(x=float(points[k][0]), y=float(points[k][1]), c=1.0) if k in points else P()
                        for k in range(18)]  # fmt: skip
        return msg

    def publish_noise_tf(self, j):
        self.tf.publish(self.m["TFMessage"](transforms=[self._ts(CAMERA[1], f"noise_{j}", (1.0, 0.0, 0.0))]))

    def received(self):
        self.rclpy.spin_once(self.node, timeout_sec=0)
        for _ in range(200):  # until a spin takes nothing: every subscription's backlog, not only the head's
            if not self.rclpy.ok():
                break
            before = self._events()
            self.rclpy.spin_once(self.node, timeout_sec=0)
            if self._events() == before and all(f.done() for *_, f in self.futures):
                break
        self._answers()
        out, self.inbox = self.inbox, []
        return out

    def _events(self):
        return len(self.inbox) + len(self.diagnostics) + len(self.markers) + len(self.gazes)

    def info(self):
        return {
            "rmw": self.rclpy.get_rmw_implementation_identifier()
            if hasattr(self.rclpy, "get_rmw_implementation_identifier")
            else "",
            "gazes": self.gazes,
            "diagnostics": self.diagnostics,
            "markers": self.markers,
            "calls": sorted(self.answers),
        }

    def close(self):
        self.node.destroy_node()
        self.rclpy.shutdown()


class CyclonePeer:
    start = 0.0

    def call(self, t):
        raise NotImplementedError("the script's calls are ROS services and graph queries: backend rclpy")

    def __init__(self, script):
        from cyclonedds.domain import DomainParticipant
        from cyclonedds.pub import DataWriter
        from cyclonedds.sub import DataReader
        from cyclonedds.topic import Topic

        from gazemimic.runtime.ros2 import dds
        from gazemimic.runtime.ros2 import types as T
        from gazemimic.runtime.ros2.robot import stamp

        self.script, self.T, self.stamp = script, T, stamp
        self.dp = DomainParticipant(int(__import__("os").environ.get("ROS_DOMAIN_ID", "0")))

        def w(name, kind, qos=None):
            return DataWriter(self.dp, Topic(self.dp, dds.ros_topic(name), kind), qos=qos or dds.writer_qos())

        self.tracked = w("/humans/bodies/tracked", T.IdsList)
        self.voices = w("/humans/voices/tracked", T.IdsList)
        self.tf = w("/tf", T.TFMessage)
        from cyclonedds.core import Policy, Qos
        from cyclonedds.util import duration

        static_qos = Qos(
            Policy.Reliability.Reliable(duration(seconds=1)),
            Policy.Durability.TransientLocal,
            Policy.History.KeepLast(1),
            dds.XCDR1,
        )
        self.tf_static = w("/tf_static", T.TFMessage, static_qos)
        self.speaking = {i: w(f"/humans/voices/{i}/is_speaking", T.Bool) for i in voice_ids(script)}
        self.persons = w("/humans/persons/tracked", T.IdsList)
        self.person_ids = []  # kept: a latched value lives as long as its writer
        for person, field, value in person_ids(script):
            writer = w(f"/humans/persons/{person}/{field}", T.String, static_qos)
            writer.write(T.String(value))
            self.person_ids.append(writer)
        self.stimuli = w("/gazemimic/stimuli", T.String)
        self.off: set = set()
        kind = T.JointAnglesWithSpeed if script.get("robot", "joint_angles") == "joint_angles" else T.JointState
        self.kind = kind
        self.reader = DataReader(
            self.dp, Topic(self.dp, dds.ros_topic(script.get("topic", "/joint_angles")), kind), qos=dds.writer_qos(100)
        )
        self.tf_static.write(T.TFMessage([self._ts(CAMERA[0], CAMERA[1], CAMERA[2])]))

    def _ts(self, parent, child, p):
        T = self.T
        return T.TransformStamped(
            T.Header(self.stamp(T, time.time()), parent),
            child,
            T.Transform(T.Vector3(*(float(v) for v in p)), T.Quaternion(0.0, 0.0, 0.0, 1.0)),
        )

    def publish_scene(self, t, k, flood=False):
        T = self.T
        ids, pos, speaking = scene(self.script, t)
        self.tracked.write(T.IdsList(T.Header(self.stamp(T, time.time()), ""), ids))
        self.tf.write(
            T.TFMessage(
                [self._ts(CAMERA[1], child, p if p else (math.nan,) * 3) for child, p in frames(self.script, pos)]
            )
        )
        if not flood:
            self.voices.write(T.IdsList(T.Header(self.stamp(T, time.time()), ""), voice_ids(self.script)))
            self.persons.write(T.IdsList(T.Header(self.stamp(T, time.time()), ""), persons_tracked(self.script, t)))
            for i, wr in self.speaking.items():
                wr.write(T.Bool(i in speaking))
            for data in stimuli(self.script, t, self.off):
                self.stimuli.write(T.String(data))

    def publish_noise_tf(self, j):
        self.tf.write(self.T.TFMessage([self._ts(CAMERA[1], f"noise_{j}", (1.0, 0.0, 0.0))]))

    def received(self):
        out = []
        for m in self.reader.take(N=100):
            if not isinstance(m, self.kind):  # InvalidSample: the writer went
                continue
            if self.kind is self.T.JointAnglesWithSpeed:
                out.append(
                    ["JointAnglesWithSpeed", list(m.joint_names), list(m.joint_angles), float(m.speed), int(m.relative)]
                )
            else:
                out.append(["JointState", list(m.name), list(m.position), list(m.velocity), 0])
        return out

    def info(self):
        return {"rmw": "cyclonedds (gazemimic types)"}

    def close(self):
        pass


if __name__ == "__main__":
    sys.exit(main())
