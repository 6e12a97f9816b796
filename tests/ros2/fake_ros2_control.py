"""A fake ros2_control robot on Eclipse Cyclone DDS, independent of the
console's DDS library: it plays `forward_command_controller`,
`joint_trajectory_controller`, `joint_state_broadcaster` and a
`vrpn_mocap`-style pose publisher, with ROS 2's topic and type names, XCDR1
and the QoS those nodes use.

The plant: the robot's URDF chain with hidden joint offsets (the console's
model does not know them), a first-order position servo, and a tool pose
published from the true joints. It prints one JSON line per event to
stdout and reads commands from stdin: `silence`, `resume`, `quit`.

Run with CYCLONEDDS_URI naming a loopback-only configuration.
"""

import argparse
import json
import math
import sys
import threading
import time
import tomllib
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

from cyclonedds.core import Policy, Qos
from cyclonedds.domain import DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import float64, int32, sequence, uint32
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration


# --- ROS 2 messages, as rosidl generates them for DDS -------------------------
@dataclass
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: int32
    nanosec: uint32


@dataclass
class Duration(IdlStruct, typename="builtin_interfaces::msg::dds_::Duration_"):
    sec: int32
    nanosec: uint32


@dataclass
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time
    frame_id: str


@dataclass
class JointState(IdlStruct, typename="sensor_msgs::msg::dds_::JointState_"):
    header: Header
    name: sequence[str]
    position: sequence[float64]
    velocity: sequence[float64]
    effort: sequence[float64]


@dataclass
class MultiArrayDimension(IdlStruct, typename="std_msgs::msg::dds_::MultiArrayDimension_"):
    label: str
    size: uint32
    stride: uint32


@dataclass
class MultiArrayLayout(IdlStruct, typename="std_msgs::msg::dds_::MultiArrayLayout_"):
    dim: sequence[MultiArrayDimension]
    data_offset: uint32


@dataclass
class Float64MultiArray(IdlStruct, typename="std_msgs::msg::dds_::Float64MultiArray_"):
    layout: MultiArrayLayout
    data: sequence[float64]


@dataclass
class JointTrajectoryPoint(IdlStruct, typename="trajectory_msgs::msg::dds_::JointTrajectoryPoint_"):
    positions: sequence[float64]
    velocities: sequence[float64]
    accelerations: sequence[float64]
    effort: sequence[float64]
    time_from_start: Duration


@dataclass
class JointTrajectory(IdlStruct, typename="trajectory_msgs::msg::dds_::JointTrajectory_"):
    header: Header
    joint_names: sequence[str]
    points: sequence[JointTrajectoryPoint]


@dataclass
class Point(IdlStruct, typename="geometry_msgs::msg::dds_::Point_"):
    x: float64
    y: float64
    z: float64


@dataclass
class Quaternion(IdlStruct, typename="geometry_msgs::msg::dds_::Quaternion_"):
    x: float64
    y: float64
    z: float64
    w: float64


@dataclass
class Pose(IdlStruct, typename="geometry_msgs::msg::dds_::Pose_"):
    position: Point
    orientation: Quaternion


@dataclass
class PoseStamped(IdlStruct, typename="geometry_msgs::msg::dds_::PoseStamped_"):
    header: Header
    pose: Pose


# --- kinematics ---------------------------------------------------------------
def matmul(a, b):
    return [[sum(a[i][k] * b[k][j] for k in range(4)) for j in range(4)] for i in range(4)]


def rpy_xyz(rpy, xyz):
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return [
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr, xyz[0]],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr, xyz[1]],
        [-sp, cp * sr, cp * cr, xyz[2]],
        [0, 0, 0, 1],
    ]


def axis_angle(axis, a):
    x, y, z = axis
    n = math.sqrt(x * x + y * y + z * z)
    x, y, z = x / n, y / n, z / n
    c, s, t = math.cos(a), math.sin(a), 1 - math.cos(a)
    return [
        [t * x * x + c, t * x * y - s * z, t * x * z + s * y, 0],
        [t * x * y + s * z, t * y * y + c, t * y * z - s * x, 0],
        [t * x * z - s * y, t * y * z + s * x, t * z * z + c, 0],
        [0, 0, 0, 1],
    ]


def floats(text, default):
    return [float(v) for v in text.split()] if text else default


class Chain:
    """The URDF's joints from its root to `tip`."""

    def __init__(self, urdf: Path, tip: str):
        root = ET.parse(urdf).getroot()
        by_child = {}
        for j in root.findall("joint"):
            by_child[j.find("child").get("link")] = j
        self.joints = []
        link = tip
        while link in by_child:
            j = by_child[link]
            o = j.find("origin")
            a = j.find("axis")
            self.joints.append(
                (
                    j.get("name"),
                    j.get("type"),
                    rpy_xyz(
                        floats(o.get("rpy") if o is not None else None, [0, 0, 0]),
                        floats(o.get("xyz") if o is not None else None, [0, 0, 0]),
                    ),
                    floats(a.get("xyz") if a is not None else None, [1, 0, 0]),
                )
            )
            link = j.find("parent").get("link")
        self.joints.reverse()

    def forward(self, q: dict):
        t = [[1 if i == j else 0 for j in range(4)] for i in range(4)]
        for name, kind, origin, axis in self.joints:
            t = matmul(t, origin)
            if kind in ("revolute", "continuous"):
                t = matmul(t, axis_angle(axis, q.get(name, 0.0)))
            elif kind == "prismatic":
                d = q.get(name, 0.0)
                t = matmul(t, [[1, 0, 0, axis[0] * d], [0, 1, 0, axis[1] * d], [0, 0, 1, axis[2] * d], [0, 0, 0, 1]])
        return t


def quaternion(m):
    tr = m[0][0] + m[1][1] + m[2][2]
    if tr > 0:
        s = math.sqrt(tr + 1.0) * 2
        return ((m[2][1] - m[1][2]) / s, (m[0][2] - m[2][0]) / s, (m[1][0] - m[0][1]) / s, 0.25 * s)
    if m[0][0] > m[1][1] and m[0][0] > m[2][2]:
        s = math.sqrt(1.0 + m[0][0] - m[1][1] - m[2][2]) * 2
        return (0.25 * s, (m[0][1] + m[1][0]) / s, (m[0][2] + m[2][0]) / s, (m[2][1] - m[1][2]) / s)
    if m[1][1] > m[2][2]:
        s = math.sqrt(1.0 + m[1][1] - m[0][0] - m[2][2]) * 2
        return ((m[0][1] + m[1][0]) / s, 0.25 * s, (m[1][2] + m[2][1]) / s, (m[0][2] - m[2][0]) / s)
    s = math.sqrt(1.0 + m[2][2] - m[0][0] - m[1][1]) * 2
    return ((m[0][2] + m[2][0]) / s, (m[1][2] + m[2][1]) / s, 0.25 * s, (m[1][0] - m[0][1]) / s)


def stamp(t):
    sec = math.floor(t)
    return Time(int(sec), min(int((t - sec) * 1e9), 999_999_999))


def say(**event):
    print(json.dumps(event), flush=True)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--robot", required=True, help="the console's robot config (TOML)")
    ap.add_argument("--rate", type=float, default=120.0)
    ap.add_argument("--domain", type=int, default=0)
    ap.add_argument("--rename", action="append", default=[], help="OLD=NEW: publish joint OLD as NEW")
    ap.add_argument("--no-controller", action="store_true", help="subscribe to no command topic")
    ap.add_argument("--pose-topic", default="/vrpn_mocap/tool/pose")
    ap.add_argument("--pose-qos", choices=["best_effort", "reliable"], default="best_effort")
    ap.add_argument("--offset", type=float, default=0.03, help="hidden joint zero offset (rad)")
    args = ap.parse_args()

    robot = tomllib.loads(Path(args.robot).read_text())
    base = Path(args.robot).parent
    chain = Chain(base / robot["urdf"], robot["end_effector_link"])
    tool = robot.get("tool", {})
    tool_t = rpy_xyz(tool.get("rpy", [0, 0, 0]), tool.get("xyz", [0, 0, 0]))
    names = robot["controlled_joints"]
    reference = robot.get("reference", {})
    # The truth the console must not know: each joint's zero is off.
    offsets = {n: args.offset * (1 if i % 2 else -1) for i, n in enumerate(names)}
    renamed = dict(r.split("=", 1) for r in args.rename)

    dp = DomainParticipant(args.domain)
    default = Qos(
        Policy.Reliability.Reliable(duration(milliseconds=100)),
        Policy.History.KeepLast(10),
        Policy.Durability.Volatile,
        Policy.DataRepresentation(use_cdrv0_representation=True),
    )
    sensor = Qos(
        Policy.Reliability.BestEffort,
        Policy.History.KeepLast(5),
        Policy.Durability.Volatile,
        Policy.DataRepresentation(use_cdrv0_representation=True),
    )
    pose_qos = sensor if args.pose_qos == "best_effort" else default
    states = DataWriter(dp, Topic(dp, "rt/joint_states", JointState, qos=default), qos=default)
    bare = args.pose_topic.lstrip("/")
    poses = DataWriter(dp, Topic(dp, f"rt/{bare}", PoseStamped, qos=pose_qos), qos=pose_qos)
    readers = []
    if not args.no_controller:
        readers.append(
            ("command", DataReader(dp, Topic(dp, "rt/forward_position_controller/commands", Float64MultiArray, qos=default), qos=default))
        )
        readers.append(
            ("trajectory", DataReader(dp, Topic(dp, "rt/joint_trajectory_controller/joint_trajectory", JointTrajectory, qos=default), qos=default))
        )

    q = {n: float(reference.get(n, 0.0)) for n in names}
    target = dict(q)
    trajectory = None  # (start time, [(t, positions)])
    publishing = threading.Event()
    publishing.set()
    quit_ = threading.Event()

    def stdin():
        for line in sys.stdin:
            cmd = line.strip()
            if cmd == "silence":
                publishing.clear()
                say(event="silenced")
            elif cmd == "resume":
                publishing.set()
                say(event="resumed")
            elif cmd == "quit":
                break
        quit_.set()

    threading.Thread(target=stdin, daemon=True).start()
    dt = 1.0 / args.rate
    alpha = 1.0 - math.exp(-2 * math.pi * 8.0 * dt)
    say(event="ready", joints=names)
    next_t = time.monotonic()
    while not quit_.is_set():
        now = time.time()
        for kind, r in readers:
            for m in r.take(64):
                if kind == "command":
                    if len(m.data) == len(names):
                        target = dict(zip(names, m.data))
                        trajectory = None
                    say(event="command", t=now, data=list(m.data), measured=[q[n] for n in names])
                else:
                    size = len(m.serialize())
                    pts = [(p.time_from_start.sec + p.time_from_start.nanosec * 1e-9, list(p.positions)) for p in m.points]
                    say(
                        event="trajectory",
                        t=now,
                        points=len(pts),
                        bytes=size,
                        joint_names=list(m.joint_names),
                        first=pts[0][1] if pts else None,
                        last=pts[-1][1] if pts else None,
                        last_time_s=pts[-1][0] if pts else None,
                        measured=[q[n] for n in names],
                    )
                    if not pts:
                        target = dict(q)  # stop here
                        trajectory = None
                    else:
                        order = list(m.joint_names)
                        trajectory = (now, [(t, dict(zip(order, p))) for t, p in pts])
        if trajectory is not None:
            start, pts = trajectory
            el = now - start
            i = 0
            while i + 1 < len(pts) and pts[i][0] < el:
                i += 1
            target = pts[i][1]
        for n in names:
            q[n] += alpha * (target[n] - q[n])
        if publishing.is_set():
            st = stamp(now)
            # The broadcaster's order is its own, with a joint the console does not control.
            order = list(reversed(names)) + ["gripper_finger_joint"]
            pos = [q[n] for n in reversed(names)] + [0.0]
            states.write(
                JointState(Header(st, ""), [renamed.get(n, n) for n in order], pos, [], [])
            )
            t = matmul(chain.forward({n: q[n] + offsets[n] for n in names}), tool_t)
            x, y, z, w = quaternion(t)
            poses.write(
                PoseStamped(Header(st, "world"), Pose(Point(t[0][3], t[1][3], t[2][3]), Quaternion(x, y, z, w)))
            )
        next_t += dt
        pause = next_t - time.monotonic()
        if pause > 0:
            time.sleep(pause)
        else:
            next_t = time.monotonic()


if __name__ == "__main__":
    main()
