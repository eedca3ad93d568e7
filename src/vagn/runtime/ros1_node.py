"""The ROS1 node: switch move_base's local planner parameters by visual context, live.

    PYTHONPATH=bundle/python python3 -m vagn.runtime.ros1_node bundle/ [_image_topic:=...]

(or `vagn-ros1-node bundle/` where vagn is installed). It reads only the bundle: runtime.yaml for
its settings, the per-context sets under ros1/, and the model (model.onnx with onnxruntime, else
model.pt with torch). It subscribes the camera (sensor_msgs/Image, or CompressedImage for a topic
ending in /compressed) and, for VG models, the LaserScan; predicts at `rate_hz` with the context
policy (hysteresis, unsure hold); on a change of set it calls dynamic_reconfigure on the planner
(`/move_base/TrajectoryPlannerROS` or `/move_base/DWAPlannerROS`) and the local costmap's
inflation layer with only the values that change (`vagn.runtime.switcher`). It publishes
`~context` (std_msgs/String, latched: the active set, "default" for the default set),
`~confidence` (std_msgs/Float32) and `~status` (std_msgs/String, JSON; `used_past` and
`odometry` say whether a memory model judged the frame with its past frame).

A memory model (the model file's `memory_m` > 0) also needs nav_msgs/Odometry on `odom_topic`
(`/odometry/filtered` on a Jackal) for the distance travelled; without fresh odometry it runs
single-frame (the current frame stands in for the past one), not the default set. A
single-frame model does not subscribe it.

Private parameters (override runtime.yaml): `~image_topic`, `~scan_topic`, `~odom_topic`,
`~rate_hz`, `~image_timeout_s`, `~odom_timeout_s`, `~backend` (auto | onnxruntime | torch).

Robots on ROS Noetic run Python 3.8 with ROS's rospy under /opt/ros/noetic; a virtualenv made
with `--system-site-packages` sees it. A Python that cannot import rospy gets the usual places
appended to sys.path (appended, so that the environment's numpy stays first).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import signal
import sys
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Dict, List, Optional, Tuple

import numpy as np

from vagn.errors import VagnError

if TYPE_CHECKING:
    from vagn.runtime.bundle import RuntimeSettings
    from vagn.runtime.memory import MemorySettings
    from vagn.runtime.model_file import ContextModel
    from vagn.runtime.predictor import ContextPredictor

NODE_NAME = "vagn_context"
ROS_PYTHON_DIRS = ("/opt/ros/noetic/lib/python3/dist-packages", "/usr/lib/python3/dist-packages")
IMAGE_ENCODINGS = {"rgb8": 3, "bgr8": 3, "rgba8": 4, "bgra8": 4, "mono8": 1}


def import_rospy() -> Any:
    """rospy, appending ROS's usual install places to sys.path when it is not importable."""
    try:
        import rospy

        return rospy
    except ImportError:
        pass
    for where in ROS_PYTHON_DIRS:
        if Path(where, "rospy").is_dir() and where not in sys.path:
            sys.path.append(where)
    try:
        import rospy
    except ImportError:
        raise VagnError("rospy cannot be imported: source ROS (setup.bash) or use a virtualenv "
                        "made with --system-site-packages") from None
    return rospy


def image_from_msg(height: int, width: int, step: int, encoding: str,
                   data: bytes) -> Tuple[np.ndarray, str]:
    """A sensor_msgs/Image's fields → an H×W×C uint8 array (row padding removed)."""
    channels = IMAGE_ENCODINGS.get(encoding)
    if channels is None:
        raise VagnError(f"image encoding '{encoding}' is not supported (8-bit colour only)")
    buf = np.frombuffer(data, dtype=np.uint8)
    if height <= 0 or width <= 0 or step < width * channels or buf.size < height * step:
        raise VagnError(f"a {height}×{width} {encoding} image with step {step} needs "
                        f"{height * step} bytes, got {buf.size}")
    rows = buf[:height * step].reshape(height, step)[:, :width * channels]
    return rows.reshape(height, width, channels), encoding


def image_from_compressed(data: bytes) -> Tuple[np.ndarray, str]:
    """A sensor_msgs/CompressedImage's data (JPEG, PNG) → a BGR array."""
    import cv2

    image = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_COLOR)
    if image is None:
        raise VagnError("a CompressedImage that OpenCV cannot decode")
    return image, "bgr8"


class ReconfigureLink:
    """One dynamic_reconfigure server, connected on first use (with a timeout)."""

    def __init__(self, rospy: Any, name: str, timeout_s: float, names: List[str],
                 on_update: Optional[Callable[[Dict[str, Any]], None]] = None) -> None:
        self.rospy = rospy
        self.name = name
        self.timeout_s = timeout_s
        self.names = names
        self.on_update = on_update  #: gets our parameters' values whenever the server publishes
        self.client: Any = None

    def _updated(self, config: Any) -> None:
        if self.on_update is not None and config:
            self.on_update({n: config[n] for n in self.names if n in config})

    def connect(self) -> Dict[str, Any]:
        """Connect; the server's current values of our parameters."""
        from dynamic_reconfigure.client import Client

        client = Client(self.name, timeout=self.timeout_s)
        if client.get_parameter_descriptions(timeout=self.timeout_s) is None:
            client.close()
            raise VagnError(f"{self.name}: no parameter descriptions within "
                            f"{self.timeout_s:g} s")
        config = client.get_configuration(timeout=self.timeout_s) or {}
        unknown = [n for n in self.names if n not in client._param_types]
        if unknown:
            client.close()
            raise VagnError(f"{self.name} has no parameter '{unknown[0]}': is this the "
                            "planner (or inflation layer) the library was tuned for?")
        self.client = client
        client.set_config_callback(self._updated)
        return {n: config[n] for n in self.names if n in config}

    def send(self, changes: Dict[str, Any]) -> Dict[str, Any]:
        if self.client is None:
            self.connect()
        try:
            return dict(self.client.update_configuration(changes))
        except Exception:
            self.close()
            raise

    def close(self) -> None:
        if self.client is not None:
            with contextlib.suppress(Exception):  # closing a half-dead client
                self.client.close()
            self.client = None


def node_predictor(model: ContextModel, settings: RuntimeSettings,
                   rate_hz: float) -> ContextPredictor:
    """The node's ContextPredictor: the model with the bundle's policy (`settings`: its
    RuntimeSettings), at the rate the node predicts (`~rate_hz` may override runtime.yaml's)."""
    from vagn.runtime.predictor import ContextPredictor

    return ContextPredictor(model, settings.policy._replace(rate_hz=float(rate_hz)))


def memory_line(memory: MemorySettings, rate_hz: float, odom_topic: str,
                odom_timeout_s: float) -> Tuple[str, str]:
    """(level, message): what a memory model needs and at which speeds it finds its past
    frame at the rate the node runs (`~rate_hz` may differ from the bundle's, which
    bundle-check checked)."""
    from vagn.runtime.memory import speed_band_mps

    slowest, fastest = speed_band_mps(memory, rate_hz)
    lo, hi = memory.range_m
    head = (f"memory: each frame is judged with the one {memory.memory_m:g} m of travel back "
            f"(by {odom_topic}; none {lo:g}–{hi:g} m back within {memory.max_age_s:g} s, or "
            f"odometry older than {odom_timeout_s:g} s: single-frame)")
    if slowest > fastest:
        return "warn", (f"{head}; at {rate_hz:g} Hz no speed finds it at every frame: most "
                        "frames will run single-frame")
    return "info", f"{head}; at {rate_hz:g} Hz every frame finds it at {slowest:.2g}–" \
                   f"{fastest:.2g} m/s"


def _parse(argv: List[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="vagn-ros1-node", description=__doc__.split("\n")[0])
    parser.add_argument("bundle", type=Path, help="the bundle directory (vagn export)")
    parser.add_argument("--backend", default=None, help="auto | onnxruntime | torch")
    parser.add_argument("--no-verify", action="store_true",
                        help="skip the sha256 check of the bundle's files at start")
    return parser.parse_args(argv)


def main(argv: Optional[List[str]] = None) -> int:
    try:
        return _run(sys.argv if argv is None else ["vagn-ros1-node", *argv])
    except VagnError as err:
        print(f"[vagn] error: {err}", file=sys.stderr)
        return 2


def _run(argv: List[str]) -> int:
    from vagn.runtime.bundle import load_bundle
    from vagn.runtime.model_file import ContextModel
    from vagn.runtime.switcher import Applier, ContextSwitcher

    args = _parse([a for a in argv[1:] if ":=" not in a])  # name:=value is ROS's (remaps)
    bundle = load_bundle(args.bundle, verify=not args.no_verify)
    st = bundle.settings
    rospy = import_rospy()

    from sensor_msgs.msg import CompressedImage, Image, LaserScan
    from std_msgs.msg import Float32, String

    rospy.init_node(NODE_NAME, disable_signals=True)
    image_topic = str(rospy.get_param("~image_topic", st.image_topic))
    scan_topic = str(rospy.get_param("~scan_topic", st.scan_topic))
    odom_topic = str(rospy.get_param("~odom_topic", st.odom_topic))
    rate_hz = float(rospy.get_param("~rate_hz", st.rate_hz))
    timeout_s = float(rospy.get_param("~image_timeout_s", st.image_timeout_s))
    odom_timeout_s = float(rospy.get_param("~odom_timeout_s", st.odom_timeout_s))
    backend = str(args.backend or rospy.get_param("~backend", "auto"))
    if rate_hz <= 0 or timeout_s <= 0 or odom_timeout_s <= 0:
        raise VagnError("~rate_hz, ~image_timeout_s and ~odom_timeout_s must be positive")

    model_path = bundle.model_file(backend)
    model = ContextModel(model_path)
    predictor = node_predictor(model, st, rate_hz)
    h, w = model.metadata.input_size
    try:  # load and warm up: a model that cannot run a blank frame is refused at the start
        predictor.probabilities(np.zeros((h, w, 3), np.uint8), "rgb8",
                                np.full(model.metadata.scan_beams_in, 1.0, np.float32)
                                if predictor.needs_scan else None)
    except Exception as err:
        raise VagnError(f"{model_path}: the model fails on a blank frame "
                        f"({type(err).__name__}: {err})") from None

    def log(level: str, message: str) -> None:
        {"info": rospy.loginfo, "warn": rospy.logwarn}.get(level, rospy.logerr)(message)

    default = bundle.sets[None]
    links = {
        "planner": ReconfigureLink(rospy, st.planner_server, st.server_timeout_s,
                                   list(default.planner)),
        "inflation": ReconfigureLink(rospy, st.inflation_server, st.server_timeout_s,
                                     list(default.inflation)),
    }
    if not default.inflation:
        del links["inflation"]
    by_name = {link.name: link for link in links.values()}
    applier = Applier({r: link.name for r, link in links.items()},
                      lambda name, changes: by_name[name].send(changes),
                      st.min_reconfigure_interval_s, log)
    switcher = ContextSwitcher(predictor, bundle.sets, applier, rate_hz, timeout_s, log,
                               odom_timeout_s=odom_timeout_s)

    pub_context = rospy.Publisher("~context", String, queue_size=1, latch=True)
    pub_confidence = rospy.Publisher("~confidence", Float32, queue_size=1)
    pub_status = rospy.Publisher("~status", String, queue_size=10)

    compressed = image_topic.rstrip("/").endswith("/compressed")
    if compressed:
        rospy.Subscriber(image_topic, CompressedImage, lambda m: switcher.on_image(
            lambda: image_from_compressed(m.data)), queue_size=1, buff_size=1 << 24)
    else:
        rospy.Subscriber(image_topic, Image, lambda m: switcher.on_image(
            lambda: image_from_msg(m.height, m.width, m.step, m.encoding, m.data)),
            queue_size=1, buff_size=1 << 24)
    if predictor.needs_scan:
        rospy.Subscriber(scan_topic, LaserScan, lambda m: switcher.on_scan(m.ranges),
                         queue_size=1)
    if predictor.has_memory:  # a single-frame model has no use for it: not subscribed
        from nav_msgs.msg import Odometry

        rospy.Subscriber(odom_topic, Odometry, lambda m: switcher.on_odom(
            m.pose.pose.position.x, m.pose.pose.position.y), queue_size=10)
    log("info", f"vagn: {len(bundle.contexts)} contexts ({', '.join(bundle.contexts)}) from "
                f"{bundle.path}, model {model_path.name} ({model.backend}), {image_topic}"
                + (f" + {scan_topic}" if predictor.needs_scan else "")
                + (f" + {odom_topic}" if predictor.has_memory else "")
                + f" at {rate_hz:g} Hz → {', '.join(by_name)}")
    if predictor.has_memory:
        log(*memory_line(model.memory, rate_hz, odom_topic, odom_timeout_s))

    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())

    def predict_loop() -> None:
        while not stop.is_set():
            switcher.frame_ready.wait(switcher.wait_s() or 0.01)
            switcher.frame_ready.clear()
            try:
                status = switcher.step()
            except Exception as err:  # a bug: logged, the default set, and on we go
                rospy.logerr(f"vagn: step failed ({type(err).__name__}: {err})")
                status = switcher.fail(f"internal error: {type(err).__name__}")
            if status is None:
                continue
            try:
                pub_context.publish(String(data=status.active or "default"))
                pub_confidence.publish(Float32(data=float(status.confidence)))
                pub_status.publish(String(data=json.dumps(status.to_dict())))
            except Exception as err:  # rospy closing down
                if not stop.is_set():
                    rospy.logwarn(f"vagn: could not publish ({err})")

    def apply_loop(role: str, link: ReconfigureLink) -> None:
        """One thread per server: connect (retrying), then update it when the target changes
        or its interval is over."""
        wake, connected, said = applier.wake[role], False, ""
        while not stop.is_set():
            if not connected:
                try:
                    link.on_update = lambda values, role=role: applier.seed(role, values, True)
                    applier.seed(role, link.connect())
                    connected = True
                    log("info", f"connected to {link.name}")
                except Exception as err:
                    if str(err) != said:
                        log("warn", f"{link.name} not reachable ({err}); retrying")
                        said = str(err)
                    stop.wait(1.0)
                    continue
            wake.clear()
            applier.step_server(role)
            due = applier.due_in(role)
            wake.wait(0.5 if due is None else max(due, 0.005))

    threads = [threading.Thread(target=predict_loop, name="vagn-predict", daemon=True)]
    threads += [threading.Thread(target=apply_loop, args=(role, link), name=f"vagn-{role}",
                                 daemon=True) for role, link in links.items()]
    for t in threads:
        t.start()
    while not stop.wait(0.1):
        if rospy.is_shutdown():
            log("error", "ROS shut down: leaving the parameters as they are")
            stop.set()
            return 1
    for event in applier.wake.values():
        event.set()
    for t in threads:
        t.join(timeout=st.server_timeout_s + 1.0)
    code = 0
    if st.restore_default_on_exit:
        applier.set_target(default, "default")
        deadline = time.monotonic() + st.server_timeout_s
        while not applier.step(force=True) and time.monotonic() < deadline:
            time.sleep(0.1)
        if applier.in_sync():
            log("info", "stopped: the default set is back")
            pub_context.publish(String(data="default"))
        else:
            log("error", "stopped, but the default set could not be put back")
            code = 1
    for link in links.values():
        link.close()
    rospy.signal_shutdown("vagn node stopped")
    return code


if __name__ == "__main__":
    raise SystemExit(main())
