"""Which topic plays which role (scan, image, cmd, odom, plan, planner_cmd).

A topic given in the config or on the command line is checked and taken. Otherwise topics are
found by message type: a single candidate is taken; among several, the first conventional name
(`CONVENTIONAL`) present is taken and the choice is reported; otherwise the error lists the
candidates and the flag that picks one. The demonstrated command is the *human's*: a teleop
topic (`*teleop*/cmd_vel`) wins over `/cmd_vel`, which twist_mux or move_base may also drive;
move_base's own output is kept as a second stream, `planner_cmd`.
"""

from __future__ import annotations

from dataclasses import dataclass

from vagn.errors import VagnError
from vagn.ingest import convert as c
from vagn.ingest.bags import TopicInfo

ROLE_TYPES: dict[str, tuple[str, ...]] = {
    "scan": (c.SCAN_TYPE, c.CLOUD_TYPE),
    "image": (c.IMAGE_TYPE, c.COMPRESSED_TYPE),
    "cmd": (c.TWIST_TYPE, c.TWIST_STAMPED_TYPE),
    "odom": (c.ODOM_TYPE,),
    "plan": (c.PATH_TYPE,),
    "planner_cmd": (c.TWIST_TYPE, c.TWIST_STAMPED_TYPE),
}
ROLE_WORDS = {
    "scan": "LaserScan or PointCloud2",
    "image": "Image or CompressedImage",
    "cmd": "Twist or TwistStamped",
    "odom": "Odometry",
    "plan": "Path",
    "planner_cmd": "Twist or TwistStamped",
}
REQUIRED = ("scan", "cmd", "odom")
CONVENTIONAL: dict[str, tuple[str, ...]] = {
    "scan": ("/scan", "/front/scan", "/base_scan", "/velodyne_points", "/points"),
    "image": (
        "/camera/image_raw",
        "/camera/rgb/image_raw",
        "/camera/color/image_raw",
        "/image_raw",
        "/camera/image_color",
        "/camera/image_raw/compressed",
        "/camera/rgb/image_raw/compressed",
        "/camera/color/image_raw/compressed",
        "/image_raw/compressed",
    ),
    "cmd": ("/joy_teleop/cmd_vel", "/bluetooth_teleop/cmd_vel", "/teleop/cmd_vel", "/cmd_vel"),
    "odom": ("/odom", "/odometry/filtered", "/jackal_velocity_controller/odom"),
    "plan": ("/move_base/NavfnROS/plan", "/move_base/GlobalPlanner/plan", "/plan"),
    "planner_cmd": ("/move_base/cmd_vel", "/nav_vel", "/cmd_vel"),
}
PLANNER_OUTPUTS = ("/move_base/cmd_vel", "/nav_vel")


@dataclass(frozen=True)
class TopicChoice:
    role: str
    topic: str
    msgtypes: tuple[str, ...]
    why: str  #: "given", "only candidate", or "conventional name among …"


def _is_teleop(topic: str) -> bool:
    return "teleop" in topic and topic.endswith("cmd_vel")


def _candidates(role: str, topics: dict[str, TopicInfo], cmd_topic: str | None) -> list[str]:
    types = ROLE_TYPES[role]
    cands = [t for t, info in topics.items() if info.msgtypes & set(types)]
    if role == "scan":
        scans = [t for t in cands if c.SCAN_TYPE in topics[t].msgtypes]
        cands = scans or [t for t in cands if not t.startswith("/move_base")]
    elif role == "image":
        cands = [t for t in cands if "depth" not in t]
        # a camera's raw and compressed streams are one camera: prefer the raw one
        cands = [
            t
            for t in cands
            if not (t.endswith("/compressed") and t[: -len("/compressed")] in cands)
        ]
    elif role == "cmd":
        teleop = [t for t in cands if _is_teleop(t)]
        others = [t for t in cands if t not in PLANNER_OUTPUTS]
        cands = teleop or others or cands
    elif role == "plan":
        cands = [t for t in cands if not t.endswith("/local_plan")]
        globals_ = [t for t in cands if not t.endswith("/global_plan")]
        cands = globals_ or cands
    elif role == "planner_cmd":
        allowed = list(PLANNER_OUTPUTS)
        if cmd_topic is not None and _is_teleop(cmd_topic):
            allowed.append("/cmd_vel")
        cands = [t for t in cands if t in allowed and t != cmd_topic]
    return cands


def choose_topics(
    topics: dict[str, TopicInfo], given: dict[str, str | None]
) -> dict[str, TopicChoice]:
    """Resolve every role; required roles raise VagnError when nothing fits."""
    chosen: dict[str, TopicChoice] = {}
    for role in ("scan", "image", "cmd", "odom", "plan", "planner_cmd"):
        flag = f"--{role.replace('_', '-')}-topic"
        want = given.get(role)
        types = ROLE_TYPES[role]
        if want:
            info = topics.get(want)
            if info is None:
                have = sorted(_candidates(role, topics, None)) or ["none"]
                raise VagnError(
                    f"topic {want} ({role}) is not in the bags; {ROLE_WORDS[role]} topics there: "
                    + ", ".join(have)
                )
            usable = tuple(sorted(info.msgtypes & set(types)))
            if not usable:
                raise VagnError(
                    f"topic {want} ({role}) has type {', '.join(sorted(info.msgtypes))}, "
                    f"expected {ROLE_WORDS[role]}"
                )
            chosen[role] = TopicChoice(role, want, usable, "given")
            continue
        cmd = chosen["cmd"].topic if "cmd" in chosen else None
        cands = _candidates(role, topics, cmd)
        if not cands:
            if role in REQUIRED:
                raise VagnError(
                    f"no {ROLE_WORDS[role]} topic ({role}) in the bags (name one with {flag})"
                )
            continue
        if len(cands) == 1:
            topic, why = cands[0], "only candidate"
        else:
            conventional = [t for t in CONVENTIONAL[role] if t in cands]
            if not conventional:
                if role == "planner_cmd":
                    continue
                raise VagnError(
                    f"several {ROLE_WORDS[role]} topics could be the {role}: "
                    f"{', '.join(sorted(cands))}; choose one with {flag}"
                )
            topic = conventional[0]
            why = f"conventional name among {', '.join(sorted(cands))}"
        chosen[role] = TopicChoice(
            role, topic, tuple(sorted(topics[topic].msgtypes & set(types))), why
        )
    return chosen
