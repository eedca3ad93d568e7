"""A stand-in for the robot, for the ROS1 node test: move_base's two dynamic_reconfigure servers
and a camera (and laser) replaying simulator frames.

Runs under Debian's Python with Debian's rospy (the test starts it with .venv/ros1/bin/python and
PYTHONPATH=<bundle>/python, for vagn.runtime.ros_params). The servers are described with the real
names, defaults and ranges of BaseLocalPlanner.cfg / DWAPlanner.cfg / InflationPlugin.cfg, so
they clamp and refuse unknown names as move_base's do; before they start, the parameters of
ros1/base.yaml are put on the parameter server, as move_base's launch file would.

The robot drives along x at `--speed` m/s all the time and publishes nav_msgs/Odometry at
50 Hz (as a Jackal's EKF on /odometry/filtered) until told `odom off`.

Commands on stdin, one a line: `play NAME` (publish the frames of NAME at 20 Hz, cycling),
`stop` (publish no frames), `odom on` / `odom off` (publish odometry or not), `quit`. Events on stdout, one JSON object a line:
`ready`; `set` (a server's update: the names and values the client sent, what it holds now, the
wall time); `status` (the node's ~status messages); `playing` (the wall time of the first frame).
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
import time

import numpy as np
import rospy
import yaml
from dynamic_reconfigure.encoding import decode_config
from dynamic_reconfigure.server import Server
from nav_msgs.msg import Odometry
from sensor_msgs.msg import Image, LaserScan
from std_msgs.msg import String

from vagn.runtime.ros_params import PLANNER_NAMESPACES, reconfigure_type

_out_lock = threading.Lock()


def emit(event: str, **fields: object) -> None:
    with _out_lock:
        sys.stdout.write(json.dumps({"event": event, **fields}) + "\n")
        sys.stdout.flush()


class RecordingServer(Server):
    """A dynamic_reconfigure server that reports what each request asked for."""

    def __init__(self, role: str, kind: str, namespace: str, names: list) -> None:
        self.role, self.names, self.sent = role, names, None
        super().__init__(reconfigure_type(kind), self._callback, namespace=namespace)

    def _set_callback(self, req):  # the service handler: remember what was sent
        self.sent = {k: v for k, v in decode_config(req.config).items() if k != "groups"}
        return super()._set_callback(req)

    def _callback(self, config, level):
        emit("set", server=self.role, t=time.time(), sent=self.sent,
             config={n: config[n] for n in self.names})
        self.sent = None
        return config


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--planner", required=True)
    parser.add_argument("--layer", required=True)
    parser.add_argument("--base", required=True, help="the bundle's ros1/base.yaml")
    parser.add_argument("--frames", required=True, help=".npz with NAME_images, NAME_scans")
    parser.add_argument("--names", required=True, help="JSON: {planner: [...], inflation: [...]}")
    parser.add_argument("--image-topic", default="/camera/image_raw")
    parser.add_argument("--scan-topic", default="/front/scan")
    parser.add_argument("--odom-topic", default="/odometry/filtered")
    parser.add_argument("--speed", type=float, default=1.25, help="m/s along x")
    parser.add_argument("--status-topic", default="/vagn_context/status")
    args = parser.parse_args()
    names = json.loads(args.names)

    rospy.init_node("fake_move_base", disable_signals=True)
    with open(args.base) as f:
        base = yaml.safe_load(f)

    def put(prefix: str, value: object) -> None:
        if isinstance(value, dict):
            for k, v in value.items():
                put(f"{prefix}/{k}", v)
        else:
            rospy.set_param(prefix, value)

    put("/move_base", base)
    ns = PLANNER_NAMESPACES[args.planner]
    RecordingServer("planner", args.planner, f"/move_base/{ns}", names["planner"])
    RecordingServer("inflation", "inflation", f"/move_base/local_costmap/{args.layer}",
                    names["inflation"])

    frames = np.load(args.frames)
    pub_image = rospy.Publisher(args.image_topic, Image, queue_size=2)
    pub_scan = rospy.Publisher(args.scan_topic, LaserScan, queue_size=2)
    rospy.Subscriber(args.status_topic, String,
                     lambda m: emit("status", t=time.time(), data=json.loads(m.data)))
    playing = {"name": None}
    stop = threading.Event()

    def publish_loop() -> None:
        k, current = 0, None
        while not stop.is_set():
            name = playing["name"]
            if name is None:
                current = None
                time.sleep(0.01)
                continue
            if name != current:
                current, k = name, 0
                emit("playing", name=name, t=time.time())
            images, scans = frames[f"{name}_images"], frames[f"{name}_scans"]
            now = rospy.Time.now()
            scan = LaserScan()
            scan.header.stamp, scan.header.frame_id = now, "front_laser"
            scan.angle_min, scan.angle_max = -np.pi, np.pi
            scan.angle_increment = float(2 * np.pi / scans.shape[1])
            scan.range_min, scan.range_max = 0.1, 30.0
            scan.ranges = scans[k % len(scans)].astype(float).tolist()
            pub_scan.publish(scan)
            img = images[k % len(images)]
            msg = Image()
            msg.header.stamp, msg.header.frame_id = now, "camera"
            msg.height, msg.width = int(img.shape[0]), int(img.shape[1])
            msg.encoding, msg.is_bigendian, msg.step = "rgb8", 0, int(img.shape[1] * 3)
            msg.data = np.ascontiguousarray(img).tobytes()
            pub_image.publish(msg)
            k += 1
            time.sleep(0.05)

    pub_odom = rospy.Publisher(args.odom_topic, Odometry, queue_size=10)
    odom_on = threading.Event()
    odom_on.set()

    def odom_loop() -> None:
        start = time.monotonic()
        while not stop.is_set():
            if odom_on.is_set():
                msg = Odometry()
                msg.header.stamp, msg.header.frame_id = rospy.Time.now(), "odom"
                msg.child_frame_id = "base_link"
                msg.pose.pose.position.x = args.speed * (time.monotonic() - start)
                msg.pose.pose.orientation.w = 1.0
                msg.twist.twist.linear.x = args.speed
                pub_odom.publish(msg)
            time.sleep(0.02)

    thread = threading.Thread(target=publish_loop, daemon=True)
    thread.start()
    odom_thread = threading.Thread(target=odom_loop, daemon=True)
    odom_thread.start()
    emit("ready", t=time.time())
    for line in sys.stdin:
        cmd = line.split()
        if not cmd:
            continue
        if cmd[0] == "play":
            playing["name"] = cmd[1]
        elif cmd[0] == "stop":
            playing["name"] = None
        elif cmd[0] == "odom":
            (odom_on.set if cmd[1] == "on" else odom_on.clear)()
            emit("odom", on=cmd[1] == "on", t=time.time())
        elif cmd[0] == "quit":
            break
    stop.set()
    thread.join(timeout=2.0)
    odom_thread.join(timeout=2.0)
    rospy.signal_shutdown("test done")
    emit("bye", t=time.time())


if __name__ == "__main__":
    main()
