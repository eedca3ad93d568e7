"""The bundle's README.md: what a robot operator needs to install, load and run it."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any, Dict, List, Optional

import vagn
from vagn.runtime.memory import MemorySettings, speed_band_mps
from vagn.runtime.switcher import ODOM_JUMP_M

if TYPE_CHECKING:
    from vagn.config import Config
    from vagn.runtime.library_file import RuntimeLibrary
    from vagn.runtime.parameter_sets import Clamp, ParameterSet

NO_DWB = (
    "No Nav2 files: this library was tuned for `base_local_planner/TrajectoryPlannerROS`, and "
    "Nav2's DWB controller has no faithful counterpart of it — TrajectoryPlanner ramps every "
    "rollout from the odometry velocity, runs its in-place rotation and escape (back-up) "
    "phases, clamps turns with `min_in_place_vel_theta` and scores with an ambiguous "
    "`meter_scoring`, none of which DWB does. Tuned values would not mean the same thing "
    "there, so no approximate file is written. For a Nav2 robot, tune with "
    "`vagn tune --planner dwa_local_planner` and export again."
)


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def render(lib: RuntimeLibrary, meta: Any, sets: Dict[Optional[str], ParameterSet],
           base: Dict[str, Any], clamped: List[Clamp], config: Config,
           runtime: Dict[str, Any], library_path: Path, model_path: Path) -> str:
    ns, layer = lib.namespace, lib.inflation_layer
    servers = runtime["servers"]
    planner_names = list(sets[None].planner)
    inflation_names = list(sets[None].inflation)
    out: List[str] = []
    add = out.append
    add(f"# vagn bundle: {len(lib.contexts)} visual contexts for {ns}\n")
    add(f"Exported by vagn {vagn.__version__} from `{library_path.name}` ({lib.planner}) and "
        f"`{model_path.name}` ({meta.modality.upper()} model: "
        f"{'camera' if meta.modality == 'v' else 'camera + laser scan'}). The node predicts the "
        "visual context from the camera and switches move_base's local planner and inflation "
        "layer to that context's parameters through dynamic_reconfigure.\n")
    add("## Files\n")
    add("| file | what |\n|---|---|")
    rows = [
        ("manifest.json", "sha256 of every file, what was clamped"),
        ("runtime.yaml", "the node's settings (servers, topics, policy, timeouts)"),
        ("library.yaml", "the parameter library as `vagn tune` wrote it"),
        ("model.onnx / model.pt", "the context model (onnxruntime / TorchScript)"),
        ("ros1/base.yaml", "the fixed parameters the library was tuned with"),
        ("ros1/default.yaml", "the default set (used whenever the node is unsure)"),
        ("ros1/contexts/*.yaml", "one set per context"),
    ]
    if lib.planner == "dwa_local_planner":
        rows += [("nav2/default.yaml, nav2/contexts/*.yaml",
                  "the same sets for Nav2's DWB controller")]
    rows += [("python/", "the node's code (Python 3.8+; nothing to install but numpy, "
                         "opencv and onnxruntime)")]
    out += [f"| `{a}` | {b} |" for a, b in rows]
    add("")
    add("## The sets\n")
    add(f"Values as the servers receive them: `{servers['planner']}` and "
        f"`{servers['inflation']}`.\n")
    header = ["set"] + planner_names + [f"{layer}/{n}" for n in inflation_names]
    add("| " + " | ".join(header) + " |")
    add("|" + "---|" * len(header))
    for ctx, pset in sets.items():
        label = "**default**" if ctx is None else ctx
        if ctx is not None and lib.fallback.get(ctx):
            label += " (default values: too few steps to tune)"
        cells = [label] + [_fmt(pset.planner[n]) for n in planner_names] + [
            _fmt(pset.inflation[n]) for n in inflation_names]
        add("| " + " | ".join(cells) + " |")
    add("")
    add("## Clamped to the robot's limits\n")
    if clamped:
        add(f"The config ({config.source}) limits the robot to max_vel_x "
            f"{config.robot.max_vel_x_mps:g} m/s and max_vel_theta "
            f"{config.robot.max_vel_theta_radps:g} rad/s; the servers' ranges apply too. "
            "These values were clamped:\n")
        out += [f"- {c.describe()}" for c in clamped]
    else:
        add(f"Nothing: every value lies within the robot's limits (max_vel_x "
            f"{config.robot.max_vel_x_mps:g} m/s, max_vel_theta "
            f"{config.robot.max_vel_theta_radps:g} rad/s) and the servers' ranges.")
    add("")
    add("## On the robot (ROS Noetic, Python 3.8)\n")
    add("1. The node needs Python ≥ 3.8 with ROS's rospy and dynamic_reconfigure, plus numpy, "
        "OpenCV and onnxruntime (or torch, which then loads model.pt). A virtualenv that sees "
        "ROS's packages keeps these apart from the system:\n")
    add("   ```\n   python3 -m venv --system-site-packages ~/vagn-venv\n"
        "   ~/vagn-venv/bin/pip install numpy opencv-python-headless onnxruntime\n   ```\n")
    add("2. Check the bundle (hashes, formats, model against library):\n")
    add("   ```\n   PYTHONPATH=bundle/python ~/vagn-venv/bin/python -m vagn.runtime.bundle "
        "bundle\n   ```\n")
    add("3. Start move_base with the parameters the library was tuned with, then the default "
        "set, e.g. in its launch file (inside the move_base node):\n")
    add("   ```xml\n   <rosparam file=\"BUNDLE/ros1/base.yaml\" command=\"load\"/>\n"
        "   <rosparam file=\"BUNDLE/ros1/default.yaml\" command=\"load\"/>\n   ```\n")
    add(f"   The files hold `{ns}/...` and `local_costmap/{layer}/...`: the inflation plugin "
        f"must be named `{layer}` in `local_costmap/plugins` (set "
        "`local_costmap.inflation_layer` in the vagn config and export again otherwise).\n")
    add("4. Run the node:\n")
    add("   ```\n   PYTHONPATH=bundle/python ~/vagn-venv/bin/python -m vagn.runtime.ros1_node "
        "bundle\n   ```\n")
    rt = runtime
    memory = meta.memory
    topics = [f"`{rt['topics']['image']}` (sensor_msgs/Image, or CompressedImage for a topic "
              "ending in `/compressed`)"]
    if meta.modality == "vg":
        topics.append(f"`{rt['topics']['scan']}` (LaserScan)")
    if memory.enabled:
        topics.append(f"`{rt['topics']['odom']}` (nav_msgs/Odometry, for the memory)")
    add("   It subscribes " + ", ".join(topics[:-1]) + (" and " if len(topics) > 1 else "")
        + topics[-1] + "; private parameters override runtime.yaml: `~image_topic`, "
        "`~scan_topic`, `~odom_topic`, `~rate_hz`, `~image_timeout_s`, `~odom_timeout_s`, "
        "`~backend` (auto, onnxruntime, torch). It publishes `~context` (std_msgs/String: the "
        "active set, `default` for the default set), `~confidence` (std_msgs/Float32) and "
        "`~status` (std_msgs/String, JSON).\n")
    pol = rt["policy"]
    add("## What the node does\n")
    add(f"- Predicts at most {pol['rate_hz']:g} times a second, on the newest image.")
    out.extend(_policy_lines(pol))
    add(f"- When unsure, keeps the current set for {pol['unsure_hold_s']:g} s, then the "
        "default set.")
    add("- Falls back to the default set at once when no image"
        + (" or scan" if meta.modality == "vg" else "")
        + f" arrived for {rt['image_timeout_s']:g} s, or when the model fails on a frame.")
    add(f"- Sends each server only the values that change, in one update per server, at most "
        f"every {rt['min_reconfigure_interval_s']:g} s; a failed update is retried with the "
        "whole set. Values come only from these files, so move_base never holds a set that "
        "is not one of them.")
    if rt["restore_default_on_exit"]:
        add("- Puts the default set back when it is stopped (Ctrl-C, SIGTERM).")
    add("")
    out.extend(_memory_lines(memory, rt))
    add("## Nav2\n")
    if lib.planner == "dwa_local_planner":
        add("`nav2/*.yaml` hold each set for Nav2's DWB controller (`controller_server` → "
            f"`FollowPath`) and the local costmap's `{config.runtime.nav2_inflation_layer}`, "
            "mapped from DWAPlannerROS: max_vel_trans → max_speed_xy, min_vel_trans → "
            "min_speed_xy, min_vel_theta → min_speed_theta, vth_samples → vtheta_samples, "
            "sim_granularity → linear_granularity, angular_sim_granularity → "
            "angular_granularity, decel limits = −acceleration limits, PathDist/PathAlign "
            "scale = 2 × path_distance_bias and GoalDist/GoalAlign scale = 2 × "
            "goal_distance_bias (DWB scales its grids by 0.5 · resolution), BaseObstacle "
            "scale = occdist_scale, use_dwa → LimitedAccelGenerator. Parameters the library "
            "does not fix take DWAPlanner's defaults. DWB still differs: its path distance is "
            "not blocked by obstacles, BaseObstacle checks the centre cell only, and it keeps "
            "the last rollout pose. Nav2 has no node here: load one file as the controller's "
            "parameters (or `ros2 param load`).")
    else:
        add(NO_DWB)
    add("")
    return "\n".join(out) + "\n"


def _policy_lines(pol: Dict[str, Any]) -> List[str]:
    """How runtime.yaml's `policy` switches, for the operator."""
    m, threshold = pol["hysteresis_frames"], pol["confidence_threshold"]
    fast = pol.get("fast_confidence")  # absent from bundles written before it existed
    if fast is None:
        return [f"- Switches to a context only after it wins {m} consecutive predictions "
                f"with confidence ≥ {threshold:g}."]
    return [f"- Switches to a context after one prediction with confidence ≥ {fast:g}; a less "
            f"confident one (≥ {threshold:g}) needs more consecutive wins, up to {m} at "
            f"{threshold:g} (each counts 1/{m} … 1 of a switch, linearly in its confidence)."]


def _memory_lines(memory: MemorySettings, rt: Dict[str, Any]) -> List[str]:
    """The memory, for the operator: what it needs, what happens without it, how to see it."""
    if not memory.enabled:
        return ["## Memory\n", "None: a single-frame model (each frame is judged alone). The node "
                "needs no odometry and does not subscribe it.\n"]
    lo, hi = memory.range_m
    rate = float(rt["policy"]["rate_hz"])
    odom, timeout = rt["topics"]["odom"], rt["odom_timeout_s"]
    slowest, fastest = speed_band_mps(memory, rate)
    lines = [f"## Memory: the frame from {memory.memory_m:g} m back\n",
             "The camera sees 0.7–3 m ahead, so at a context's end the current frame alone "
             "shows the next context. The model also takes the frame it saw "
             f"{memory.memory_m:g} m of travel earlier (distance along the odometry's path, the "
             "same at every speed): the node keeps the frames it judged and, at each frame, "
             f"gives the model the one nearest to {memory.memory_m:g} m back, if it lies "
             f"{lo:g}–{hi:g} m back (the distances the model was trained on) and is at most "
             f"{memory.max_age_s:g} s old.\n",
             f"- **It needs odometry**: nav_msgs/Odometry on `{odom}` (`~odom_topic` to change "
             "it; any frame: only the distance between its positions counts). Check with "
             f"`rostopic hz {odom}`.",
             f"- **Without it** (no message for {timeout:g} s, or none at all) the node runs "
             "in single-frame mode: each frame is judged with itself standing in for the past "
             "one, as at the start (the model was trained that way too), and it keeps "
             "switching — it does not fall back to the default set. It logs `odometry "
             "stopped: single-frame mode` once, and `odometry back: the memory is used again` "
             "when it returns; the frames it remembered are forgotten.",
             "- When the robot stops, turns on the spot or backs up, no frame lies "
             f"{lo:g}–{hi:g} m back within {memory.max_age_s:g} s: single-frame until it has "
             f"driven {lo:g} m again. A jump of the odometry by more than {ODOM_JUMP_M:g} m "
             "between two messages (a restarted EKF) starts the memory again."]
    if slowest <= fastest:
        lines.append(f"- At {rate:g} predictions a second (a frame remembered every "
                     f"{1 / rate:g} s) every frame finds its past frame between "
                     f"{slowest:.2g} and {fastest:.2g} m/s; faster, some frames are judged "
                     "single-frame. A lower `~rate_hz` narrows that band.")
    else:
        lines.append(f"- At {rate:g} predictions a second no speed finds the past frame at "
                     "every frame: most frames are judged single-frame.")
    lines.append("- **To see it work**: `rostopic echo ~status` (the node's, e.g. "
                 "`/vagn_context/status`) — `\"used_past\": true` when the frame was judged with "
                 "its past frame, `\"odometry\"`: `fresh`, `stopped` (single-frame mode), "
                 "`starting`.\n")
    return lines
