"""The robot bundle: `vagn export` writes it, `vagn bundle-check` and the robot node read it.

```
bundle/
  manifest.json        format, planner, contexts, what was clamped, sha256 of every other file
  README.md            for the robot's operator
  runtime.yaml         the node's settings: servers, topics, policy, timeouts, the sets' files
  library.yaml         the library as `vagn tune` wrote it
  model.onnx           the context model (onnxruntime) ...
  model.pt             ... and its TorchScript twin (torch, when onnxruntime is absent)
  ros1/base.yaml       the fixed parameters the library was tuned with (`rosparam load` once)
  ros1/default.yaml    the default set, as rosparam YAML under move_base's namespace
  ros1/contexts/C.yaml one set per context
  nav2/...             dwa_local_planner libraries: the same sets for Nav2's DWB controller
  python/vagn/...      the runtime code the node runs from (Python 3.8+, no install needed)
```

Every value is clamped to the robot's limits (config `robot`) and to the range of the
dynamic_reconfigure server that receives it (`ros_params`), and whatever was clamped is listed
in the manifest and the README. The bundle is written into a temporary sibling and renamed into
place, so a failed export leaves no half bundle.

This module runs on the robot too (the node loads bundles with it): Python 3.8, no training code.
Only `export_bundle` needs the development machine (vagn.config, vagn.atomic), imported there.
"""

from __future__ import annotations

import hashlib
import json
import re
import shutil
from pathlib import Path
from typing import TYPE_CHECKING, Any, Dict, List, NamedTuple, Optional, Tuple, Union

import yaml

import vagn
from vagn.errors import VagnError
from vagn.runtime.bundle_readme import render
from vagn.runtime.library_file import Number, RuntimeLibrary, load_library
from vagn.runtime.memory import MemorySettings, min_rate_hz, speed_band_mps
from vagn.runtime.parameter_sets import Clamp, ParameterSet
from vagn.runtime.policy import PolicySettings
from vagn.runtime.ros_params import (
    PLANNER_NAMESPACES,
    CfgParam,
    clamp,
    inflation_table,
    planner_table,
    type_matches,
)

if TYPE_CHECKING:
    from vagn.config import Config

FORMAT_VERSION = 1
KIND = "vagn-bundle"
MANIFEST = "manifest.json"
RUNTIME = "runtime.yaml"
README = "README.md"
LIBRARY = "library.yaml"
MODEL_ONNX = "model.onnx"
MODEL_PT = "model.pt"
ROS1_BASE = "ros1/base.yaml"
ROS1_DEFAULT = "ros1/default.yaml"
NAV2_DEFAULT = "nav2/default.yaml"
CONTEXT_NAME = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.-]*$")
IGNORED = ("__pycache__",)  #: folders Python may add under python/ when the node runs
#: what a runtime.yaml written before memory models gets (vagn.config.RuntimeConfig's defaults)
DEFAULT_ODOM_TOPIC = "/odometry/filtered"
DEFAULT_ODOM_TIMEOUT_S = 0.5

#: Nav2's DWB (docs/dwa_local_planner.md §8): DWAPlannerROS name → FollowPath parameters and the
#: factor applied
NAV2_MAP = {
    "max_vel_x": (("max_vel_x", 1.0),), "min_vel_x": (("min_vel_x", 1.0),),
    "max_vel_y": (("max_vel_y", 1.0),), "min_vel_y": (("min_vel_y", 1.0),),
    "max_vel_theta": (("max_vel_theta", 1.0),),
    "max_vel_trans": (("max_speed_xy", 1.0),), "min_vel_trans": (("min_speed_xy", 1.0),),
    "min_vel_theta": (("min_speed_theta", 1.0),),
    "acc_lim_x": (("acc_lim_x", 1.0), ("decel_lim_x", -1.0)),
    "acc_lim_y": (("acc_lim_y", 1.0), ("decel_lim_y", -1.0)),
    "acc_lim_theta": (("acc_lim_theta", 1.0), ("decel_lim_theta", -1.0)),
    "vx_samples": (("vx_samples", 1),), "vy_samples": (("vy_samples", 1),),
    "vth_samples": (("vtheta_samples", 1),),
    "sim_time": (("sim_time", 1.0),), "sim_granularity": (("linear_granularity", 1.0),),
    "angular_sim_granularity": (("angular_granularity", 1.0),),
    "path_distance_bias": (("PathDist.scale", 2.0), ("PathAlign.scale", 2.0)),
    "goal_distance_bias": (("GoalDist.scale", 2.0), ("GoalAlign.scale", 2.0)),
    "forward_point_distance": (("PathAlign.forward_point_distance", 1.0),
                               ("GoalAlign.forward_point_distance", 1.0)),
    "occdist_scale": (("BaseObstacle.scale", 1.0),),
    "oscillation_reset_dist": (("Oscillation.oscillation_reset_dist", 1.0),),
    "oscillation_reset_angle": (("Oscillation.oscillation_reset_angle", 1.0),),
}
NAV2_CRITICS = ["RotateToGoal", "Oscillation", "BaseObstacle", "GoalAlign", "PathAlign",
                "PathDist", "GoalDist"]
NAV2_GENERATORS = {True: "dwb_plugins::LimitedAccelGenerator",
                   False: "dwb_plugins::StandardTrajectoryGenerator"}


class RuntimeSettings:
    """runtime.yaml: everything the node needs besides the sets and the model."""

    def __init__(self, data: Any, where: str) -> None:
        def fail(msg: str) -> VagnError:
            return VagnError(f"{where}: {msg}")

        if not isinstance(data, dict) or data.get("format_version") != FORMAT_VERSION:
            raise fail("not a vagn runtime.yaml of format_version 1")
        try:
            self.planner = str(data["planner"])
            servers = data["servers"]
            self.planner_server = str(servers["planner"])
            self.inflation_server = str(servers["inflation"])
            topics = data["topics"]
            self.image_topic = str(topics["image"])
            self.scan_topic = str(topics["scan"])
            # a bundle written before memory models has no odometry keys: the defaults
            self.odom_topic = str(topics.get("odom", DEFAULT_ODOM_TOPIC))
            self.odom_timeout_s = float(data.get("odom_timeout_s", DEFAULT_ODOM_TIMEOUT_S))
            # a bundle written before a policy key existed loads with the value that behaves
            # as it did (`PolicySettings.from_yaml`)
            self.policy = PolicySettings.from_yaml(data["policy"])
            self.rate_hz = self.policy.rate_hz
            self.image_timeout_s = float(data["image_timeout_s"])
            self.min_reconfigure_interval_s = float(data["min_reconfigure_interval_s"])
            self.server_timeout_s = float(data["server_timeout_s"])
            self.restore_default_on_exit = bool(data["restore_default_on_exit"])
            self.modality = str(data["modality"])
            sets = data["sets"]
            self.default_file = str(sets["default"])
            self.context_files = {str(k): str(v) for k, v in sets["contexts"].items()}
            self.models = {str(k): str(v) for k, v in data["models"].items()}
        except (KeyError, TypeError, ValueError, AttributeError) as err:
            raise fail(f"missing or bad key ({err})") from None
        if self.planner not in PLANNER_NAMESPACES:
            raise fail(f"unknown planner '{self.planner}'")
        problem = self.policy.problem()
        if problem is not None:
            raise fail(f"policy: {problem}")
        if (self.image_timeout_s <= 0 or self.min_reconfigure_interval_s < 0
                or self.server_timeout_s <= 0 or self.odom_timeout_s <= 0):
            raise fail("timeouts out of range")
        if not (self.image_topic and self.scan_topic and self.odom_topic):
            raise fail("topics.image, topics.scan and topics.odom must be ROS names, not empty")
        self.data = data


class Bundle:
    """A loaded (and verified) bundle: settings, library, the sets, the model files."""

    def __init__(self, path: Path, manifest: Dict[str, Any], settings: RuntimeSettings,
                 library: RuntimeLibrary, sets: Dict[Optional[str], ParameterSet]) -> None:
        self.path = path
        self.manifest = manifest
        self.settings = settings
        self.library = library
        self.sets = sets  #: None: the default set

    @property
    def contexts(self) -> List[str]:
        return [c for c in self.sets if c is not None]

    def model_file(self, backend: str = "auto") -> Path:
        """The model file to load: model.onnx when onnxruntime can be imported (or
        backend="onnxruntime"), else model.pt for torch."""
        import importlib.util

        files = self.settings.models
        if backend == "auto":
            if "onnx" in files and importlib.util.find_spec("onnxruntime") is not None:
                backend = "onnxruntime"
            elif "torchscript" in files and importlib.util.find_spec("torch") is not None:
                backend = "torch"
            else:
                raise VagnError(f"{self.path}: neither onnxruntime (for {MODEL_ONNX}) nor torch "
                                f"(for {MODEL_PT}) can be imported: pip install onnxruntime")
        key = {"onnxruntime": "onnx", "torch": "torchscript"}.get(backend)
        if key is None or key not in files:
            raise VagnError(f"{self.path}: no model file for backend '{backend}'")
        return self.path / files[key]


# ---------------------------------------------------------------------------------- export
class ExportResult(NamedTuple):
    out: Path
    contexts: List[str]
    files: List[str]
    clamped: List[Clamp]
    nav2: bool

    def summary(self) -> str:
        lines = [f"wrote {self.out}: {len(self.contexts)} contexts ({', '.join(self.contexts)}), "
                 f"{len(self.files)} files" + (", Nav2 DWB files" if self.nav2 else "")]
        if self.clamped:
            lines.append(f"clamped {len(self.clamped)} values to the robot's limits:")
            lines += ["  " + c.describe() for c in self.clamped]
        return "\n".join(lines)


def export_bundle(library: Union[str, Path], model: Union[str, Path], out: Union[str, Path],
                  config: Config, force: bool = False) -> ExportResult:
    """Write the bundle for `library.yaml` and `model.pt` (its `model.onnx` beside it)."""
    from vagn.atomic import remove_path, replace_path, temporary_sibling

    library, model, out = Path(library), Path(model), Path(out)
    lib = load_library(library)
    layer = config.local_costmap.inflation_layer
    if not re.match(r"^[A-Za-z_][A-Za-z0-9_]*$", layer):
        raise VagnError(f"local_costmap.inflation_layer '{layer}' is not a ROS name")
    lib.inflation_layer = layer
    for name in lib.contexts:
        if not CONTEXT_NAME.match(name):
            raise VagnError(f"{library}: context name '{name}' cannot be a file name in the "
                            "bundle (letters, digits, _ . - only)")
    models = _model_files(model)
    meta = _check_models(models)
    if sorted(meta.contexts) != sorted(lib.contexts):
        raise VagnError(f"{model}: the model's contexts ({', '.join(meta.contexts)}) are not "
                        f"the library's ({', '.join(lib.contexts)}): train and tune on the "
                        "same segments")
    if out.exists() and not (out.is_dir() and not any(out.iterdir())) and not force:
        raise VagnError(f"{out} exists: pass --force to replace it")

    clamped: List[Clamp] = []
    sets: Dict[Optional[str], ParameterSet] = {}
    for ctx in [None, *lib.contexts]:
        sets[ctx] = _robot_set(lib, lib.values(ctx), ctx or "default set", config, clamped)
    base = _base_parameters(lib, config, clamped)
    nav2 = lib.planner == "dwa_local_planner"

    tmp = temporary_sibling(out, directory=True)
    try:
        shutil.copyfile(library, tmp / LIBRARY)
        model_keys = {}
        for key, src in models.items():
            name = MODEL_ONNX if key == "onnx" else MODEL_PT
            shutil.copyfile(src, tmp / name)
            model_keys[key] = name
        _write_yaml(tmp / ROS1_BASE, base)
        context_files = {}
        for ctx, pset in sets.items():
            rel = ROS1_DEFAULT if ctx is None else f"ros1/contexts/{ctx}.yaml"
            _write_yaml(tmp / rel, ros1_document(lib, pset))
            if ctx is not None:
                context_files[ctx] = rel
            if nav2:
                rel2 = NAV2_DEFAULT if ctx is None else f"nav2/contexts/{ctx}.yaml"
                _write_yaml(tmp / rel2, nav2_document(lib, pset, base, config))
        runtime = _runtime_document(lib, config, meta.modality, context_files, model_keys)
        _write_yaml(tmp / RUNTIME, runtime)
        _copy_runtime_code(tmp / "python")
        (tmp / README).write_text(render(lib, meta, sets, base, clamped, config, runtime,
                                         library, model))
        files = _hash_tree(tmp)
        manifest = {
            "format_version": FORMAT_VERSION, "kind": KIND, "vagn_version": vagn.__version__,
            "planner": lib.planner, "namespace": lib.namespace, "inflation_layer": layer,
            "modality": meta.modality, "contexts": list(lib.contexts),
            "fallback_contexts": [c for c, f in lib.fallback.items() if f],
            "nav2": nav2, "clamped": [c._asdict() for c in clamped], "files": files,
        }
        (tmp / MANIFEST).write_text(json.dumps(manifest, indent=2, sort_keys=False) + "\n")
        replace_path(tmp, out)
    except BaseException:
        remove_path(tmp)
        raise
    return ExportResult(out, list(lib.contexts), sorted(files) + [MANIFEST], clamped, nav2)


def _model_files(model: Path) -> Dict[str, Path]:
    if not model.is_file():
        raise VagnError(f"model file not found: {model}")
    if model.suffix not in (".pt", ".onnx"):
        raise VagnError(f"{model}: --model must be the .pt (or .onnx) file that vagn train wrote")
    onnx, pt = model.with_suffix(".onnx"), model.with_suffix(".pt")
    if not onnx.is_file():
        raise VagnError(f"{onnx} not found beside {model}: vagn train writes both files, and "
                        "robots without torch need the ONNX one")
    files = {"onnx": onnx}
    if pt.is_file():
        files["torchscript"] = pt
    return files


def _check_models(models: Dict[str, Path]) -> Any:
    from vagn.runtime.model_file import ContextModel

    metas = {}
    for key, path in models.items():
        metas[key] = ContextModel(path).metadata
    first = metas["onnx"]
    for key, meta in metas.items():
        if (meta.contexts, meta.modality, meta.input_size) != (first.contexts, first.modality,
                                                               first.input_size):
            raise VagnError(f"{models[key]} and {models['onnx']} are not the same model "
                            "(their metadata differ)")
    return first


def _robot_set(lib: RuntimeLibrary, values: Dict[str, Number], label: str, config: Config,
               clamped: List[Clamp]) -> ParameterSet:
    """A library set → the values the servers receive: the robot's limits, ROS's couplings,
    the servers' ranges."""
    robot = config.robot
    limits = {"max_vel_x": (robot.max_vel_x_mps, "robot.max_vel_x_mps"),
              "max_vel_theta": (robot.max_vel_theta_radps, "robot.max_vel_theta_radps")}
    values = dict(values)
    for name, (limit, why) in limits.items():
        if name in values and values[name] > limit:
            clamped.append(Clamp(label, name, values[name], float(limit), why))
            values[name] = float(limit)
    planner = _server_clamp(lib.planner_values(values), planner_table(lib.planner),
                            f"{lib.namespace} range", label, clamped)
    inflation = _server_clamp(lib.inflation_values(values), inflation_table(),
                              "InflationPlugin range", label, clamped)
    return ParameterSet(planner, inflation)


def _server_clamp(values: Dict[str, Any], cfg: Dict[str, CfgParam], why: str, label: str,
                  clamped: List[Clamp]) -> Dict[str, Any]:
    out = {}
    for name, value in values.items():
        held = clamp(cfg[name], value)
        if isinstance(held, (int, float)) and not isinstance(held, bool) and held != value:
            lo, hi = cfg[name].min, cfg[name].max
            clamped.append(Clamp(label, name, value, held, f"{why} [{lo:g}, {hi:g}]"))
        out[name] = held
    return out


def _base_parameters(lib: RuntimeLibrary, config: Config, clamped: List[Clamp]) -> Dict[str, Any]:
    """The fixed parameters the library was tuned with, for move_base's launch."""
    cfg = planner_table(lib.planner)
    planner: Dict[str, Any] = {}
    top: Dict[str, Any] = {}
    robot = config.robot
    limits = {"acc_lim_x": robot.acc_lim_x_mps2, "acc_lim_theta": robot.acc_lim_theta_radps2}
    for name, value in lib.fixed.items():
        if name == "controller_frequency":  # move_base's own parameter (searched upward)
            top[name] = value
            continue
        if name in limits and isinstance(value, (int, float)) and value > limits[name]:
            clamped.append(Clamp("base", name, value, float(limits[name]), "robot limit"))
            value = float(limits[name])
        if name in cfg and type_matches(cfg[name], value):
            held = clamp(cfg[name], value)
            if held != value:
                clamped.append(Clamp("base", name, value, held, f"{lib.namespace} range"))
            value = held
        planner[name] = value
    inflation: Dict[str, Any] = {"cost_scaling_factor": config.local_costmap.cost_scaling_factor}
    if "inflation_radius" not in lib.names:
        inflation["inflation_radius"] = config.local_costmap.inflation_radius_m
    return {**top, lib.namespace: planner,
            "local_costmap": {lib.inflation_layer: inflation}}


def ros1_document(lib: RuntimeLibrary, pset: ParameterSet) -> Dict[str, Any]:
    """rosparam YAML for move_base's namespace (`rosparam load FILE /move_base`)."""
    doc: Dict[str, Any] = {lib.namespace: dict(pset.planner)}
    if pset.inflation:
        doc["local_costmap"] = {lib.inflation_layer: dict(pset.inflation)}
    return doc


def nav2_document(lib: RuntimeLibrary, pset: ParameterSet, base: Dict[str, Any],
                  config: Config) -> Dict[str, Any]:
    """A Nav2 parameter file: DWB's FollowPath and the local costmap's inflation layer, from a
    dwa_local_planner set, its fixed parameters and DWAPlanner's defaults
    (docs/dwa_local_planner.md §8)."""
    cfg = planner_table("dwa_local_planner")
    values: Dict[str, Any] = {n: p.default for n, p in cfg.items()}
    values.update(base.get(lib.namespace, {}))
    values.update(pset.planner)
    follow: Dict[str, Any] = {"plugin": "dwb_core::DWBLocalPlanner", "critics": NAV2_CRITICS,
                              "trajectory_generator_name": NAV2_GENERATORS[bool(values["use_dwa"])]}
    for name, targets in NAV2_MAP.items():
        for target, factor in targets:
            v = values[name]
            follow[target] = int(v) if isinstance(factor, int) else float(v) * factor
    controller: Dict[str, Any] = {}
    if "controller_frequency" in base:
        controller["controller_frequency"] = float(base["controller_frequency"])
    controller["FollowPath"] = follow
    inflation = dict(base["local_costmap"][lib.inflation_layer])
    inflation.update(pset.inflation)
    layer = config.runtime.nav2_inflation_layer
    return {"controller_server": {"ros__parameters": controller},
            "local_costmap": {"local_costmap": {"ros__parameters": {layer: inflation}}}}


def _runtime_document(lib: RuntimeLibrary, config: Config, modality: str,
                      context_files: Dict[str, str], models: Dict[str, str]) -> Dict[str, Any]:
    rt, ctx = config.runtime, config.context
    mb = rt.move_base.rstrip("/")
    return {
        "format_version": FORMAT_VERSION,
        "planner": lib.planner,
        "modality": modality,
        "servers": {"planner": f"{mb}/{lib.namespace}",
                    "inflation": f"{mb}/local_costmap/{lib.inflation_layer}"},
        "topics": {"image": rt.image_topic, "scan": rt.scan_topic, "odom": rt.odom_topic},
        "policy": PolicySettings.from_context(ctx).to_yaml(),
        "image_timeout_s": rt.image_timeout_s,
        "odom_timeout_s": rt.odom_timeout_s,
        "min_reconfigure_interval_s": rt.min_reconfigure_interval_s,
        "server_timeout_s": rt.server_timeout_s,
        "restore_default_on_exit": rt.restore_default_on_exit,
        "sets": {"default": ROS1_DEFAULT, "contexts": context_files},
        "models": models,
    }


def _copy_runtime_code(dest: Path) -> None:
    """vagn/__init__.py, vagn/errors.py and vagn/runtime/*.py: all the node imports."""
    src = Path(vagn.__file__).resolve().parent
    (dest / "vagn" / "runtime").mkdir(parents=True)
    for rel in ("__init__.py", "errors.py"):
        shutil.copyfile(src / rel, dest / "vagn" / rel)
    for path in sorted((src / "runtime").glob("*.py")):
        shutil.copyfile(path, dest / "vagn" / "runtime" / path.name)


def _write_yaml(path: Path, data: Any) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(data, sort_keys=False, default_flow_style=False))


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _tree(root: Path) -> List[str]:
    out = []
    for path in sorted(root.rglob("*")):
        rel = path.relative_to(root)
        if any(part in IGNORED for part in rel.parts) or path.suffix == ".pyc":
            continue
        if path.is_file() and rel.as_posix() != MANIFEST:
            out.append(rel.as_posix())
    return out


def _hash_tree(root: Path) -> Dict[str, Dict[str, Any]]:
    return {rel: {"sha256": _sha256(root / rel), "bytes": (root / rel).stat().st_size}
            for rel in _tree(root)}


# ---------------------------------------------------------------------------- load and check
def read_manifest(path: Union[str, Path]) -> Dict[str, Any]:
    path = Path(path)
    if not path.is_dir():
        raise VagnError(f"bundle not found: {path}")
    mpath = path / MANIFEST
    if not mpath.is_file():
        raise VagnError(f"{path}: no {MANIFEST}: not a vagn bundle (vagn export writes one)")
    try:
        manifest = json.loads(mpath.read_text())
    except ValueError:
        raise VagnError(f"{mpath}: not valid JSON") from None
    if not isinstance(manifest, dict) or manifest.get("kind") != KIND:
        raise VagnError(f"{mpath}: not a vagn bundle manifest")
    if manifest.get("format_version") != FORMAT_VERSION:
        raise VagnError(f"{mpath}: bundle format_version {manifest.get('format_version')!r} is "
                        f"not supported (this vagn reads {FORMAT_VERSION})")
    if not isinstance(manifest.get("files"), dict):
        raise VagnError(f"{mpath}: damaged manifest (no 'files')")
    return manifest


def verify_hashes(path: Path, manifest: Dict[str, Any]) -> None:
    files = manifest["files"]
    for rel, entry in files.items():
        f = path / rel
        if not f.is_file():
            raise VagnError(f"{f}: listed in the manifest but missing")
        if not isinstance(entry, dict) or _sha256(f) != entry.get("sha256"):
            raise VagnError(f"{f}: sha256 differs from the manifest (the file was changed)")
    extra = sorted(set(_tree(path)) - set(files))
    if extra:
        raise VagnError(f"{path / extra[0]}: not listed in the manifest (the bundle was "
                        "changed)")


def load_bundle(path: Union[str, Path], verify: bool = True) -> Bundle:
    """Read a bundle (verifying every hash unless `verify` is False)."""
    path = Path(path)
    manifest = read_manifest(path)
    if verify:
        verify_hashes(path, manifest)
    settings = RuntimeSettings(_read_yaml(path / RUNTIME), str(path / RUNTIME))
    library = load_library(path / LIBRARY)
    library.inflation_layer = str(manifest.get("inflation_layer", library.inflation_layer))
    if library.planner != settings.planner:
        raise VagnError(f"{path / RUNTIME}: planner '{settings.planner}' is not the library's "
                        f"'{library.planner}'")
    if sorted(settings.context_files) != sorted(library.contexts):
        raise VagnError(f"{path / RUNTIME}: its sets ({', '.join(settings.context_files)}) are "
                        f"not the library's contexts ({', '.join(library.contexts)})")
    sets: Dict[Optional[str], ParameterSet] = {
        None: read_ros1_set(path / settings.default_file, library)}
    for name in library.contexts:
        sets[name] = read_ros1_set(path / settings.context_files[name], library)
    return Bundle(path, manifest, settings, library, sets)


def read_ros1_set(path: Path, lib: RuntimeLibrary) -> ParameterSet:
    """A per-context rosparam file, checked against the servers' descriptions."""
    data = _read_yaml(path)
    where = str(path)
    if not isinstance(data, dict) or lib.namespace not in data:
        raise VagnError(f"{where}: needs the planner's namespace '{lib.namespace}'")
    extra = sorted(set(data) - {lib.namespace, "local_costmap"})
    if extra:
        raise VagnError(f"{where}: unexpected key '{extra[0]}'")
    planner = _checked(data[lib.namespace], planner_table(lib.planner), f"{where}: "
                       f"{lib.namespace}")
    inflation: Dict[str, Number] = {}
    if "local_costmap" in data:
        costmap = data["local_costmap"]
        if not isinstance(costmap, dict) or set(costmap) != {lib.inflation_layer}:
            raise VagnError(f"{where}: local_costmap must hold exactly the inflation layer "
                            f"'{lib.inflation_layer}'")
        inflation = _checked(costmap[lib.inflation_layer], inflation_table(),
                             f"{where}: local_costmap/{lib.inflation_layer}")
    wanted = set(lib.planner_values(lib.default)) | set(lib.inflation_values(lib.default))
    if set(planner) | set(inflation) != wanted:
        raise VagnError(f"{where}: must give exactly {sorted(wanted)}")
    return ParameterSet(planner, inflation)


def _checked(values: Any, cfg: Dict[str, CfgParam], where: str) -> Dict[str, Number]:
    if not isinstance(values, dict) or not values:
        raise VagnError(f"{where} must be a mapping of parameters")
    out: Dict[str, Number] = {}
    for name, value in values.items():
        if name not in cfg:
            raise VagnError(f"{where}: unknown parameter '{name}'")
        param = cfg[name]
        if not type_matches(param, value) or param.type not in ("int", "double"):
            raise VagnError(f"{where}: '{name}' must be a {param.type}, got {value!r}")
        if clamp(param, value) != value:
            raise VagnError(f"{where}: '{name}' = {value} lies outside [{param.min}, {param.max}]")
        out[name] = int(value) if param.type == "int" else float(value)
    return out


def _read_yaml(path: Path) -> Any:
    if not path.is_file():
        raise VagnError(f"{path}: missing")
    try:
        return yaml.safe_load(path.read_text())
    except yaml.YAMLError as err:
        raise VagnError(f"{path}: not valid YAML ({str(err).splitlines()[0]})") from None


class CheckReport(NamedTuple):
    path: Path
    contexts: List[str]
    files: int
    models: List[str]
    notes: List[str]

    def summary(self) -> str:
        lines = [f"{self.path}: bundle OK — {self.files} hashes verified, contexts "
                 f"{', '.join(self.contexts)}, model {', '.join(self.models)}"]
        return "\n".join(lines + ["  " + n for n in self.notes])


def check_bundle(path: Union[str, Path]) -> CheckReport:
    """`vagn bundle-check`: hashes, the formats of every file, the model against the library,
    its memory against runtime.yaml (`check_memory`). Raises VagnError naming the first file
    at fault."""
    path = Path(path)
    bundle = load_bundle(path, verify=True)
    manifest, lib = bundle.manifest, bundle.library
    notes: List[str] = []
    if manifest.get("planner") != lib.planner or sorted(manifest.get("contexts", [])) != sorted(
            lib.contexts):
        raise VagnError(f"{path / MANIFEST}: planner or contexts differ from {LIBRARY}")
    _check_base(path / ROS1_BASE, lib)
    if lib.planner == "dwa_local_planner":
        for rel in [NAV2_DEFAULT] + [f"nav2/contexts/{c}.yaml" for c in lib.contexts]:
            _check_nav2(path / rel)
    elif (path / "nav2").exists():
        raise VagnError(f"{path / 'nav2'}: a TrajectoryPlanner bundle has no Nav2 files")
    import importlib.util

    loaded = []
    memories: List[Tuple[str, MemorySettings]] = []
    from vagn.runtime.model_file import ContextModel

    for key, rel in bundle.settings.models.items():
        needs = "onnxruntime" if key == "onnx" else "torch"
        if importlib.util.find_spec(needs) is None:
            notes.append(f"{rel} not loaded: {needs} is not installed here")
            continue
        meta = ContextModel(path / rel).metadata
        if sorted(meta.contexts) != sorted(lib.contexts):
            raise VagnError(f"{path / rel}: the model's contexts ({', '.join(meta.contexts)}) "
                            f"are not the library's ({', '.join(lib.contexts)})")
        if meta.modality != bundle.settings.modality:
            raise VagnError(f"{path / rel}: modality '{meta.modality}' is not runtime.yaml's "
                            f"'{bundle.settings.modality}'")
        if memories and (meta.memory.enabled or memories[0][1].enabled) \
                and meta.memory != memories[0][1]:
            raise VagnError(f"{path / rel}: its memory ({_memory_text(meta.memory)}) is not "
                            f"{memories[0][0]}'s ({_memory_text(memories[0][1])})")
        memories.append((rel, meta.memory))
        loaded.append(rel)
    if not loaded:
        raise VagnError(f"{path}: no model file could be loaded here (install onnxruntime)")
    notes += check_memory(bundle, memories[0][1], str(path / RUNTIME))
    return CheckReport(path, lib.context_names, len(manifest["files"]), loaded, notes)


def _memory_text(memory: MemorySettings) -> str:
    if not memory.enabled:
        return "single-frame"
    lo, hi = memory.range_m
    return f"{memory.memory_m:g} m back, range [{lo:g}, {hi:g}] m, ≤ {memory.max_age_s:g} s old"


def top_speeds(bundle: Bundle) -> Dict[Optional[str], float]:
    """Each set's max_vel_x (the set's, else the library's fixed value): how fast the planner
    drives with it. Empty when the library gives none."""
    out: Dict[Optional[str], float] = {}
    fixed = bundle.library.fixed.get("max_vel_x")
    for ctx, pset in bundle.sets.items():
        v = pset.planner.get("max_vel_x", fixed)
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            out[ctx] = float(v)
    return out


def check_memory(bundle: Bundle, memory: MemorySettings, where: str) -> List[str]:
    """A memory model against runtime.yaml: the odometry it needs and the speeds at which
    every frame finds its past frame at the bundle's rate_hz (`memory.speed_band_mps`).
    Refused where no speed works or where even the slowest set's top speed is beyond the
    band (the memory would almost never be used); a note where only faster sets leave it."""
    st = bundle.settings
    if not memory.enabled:
        return ["single-frame model: odometry is not used"]
    rate = st.rate_hz
    slowest, fastest = speed_band_mps(memory, rate)
    lo, hi = memory.range_m
    what = (f"a memory model ({_memory_text(memory)}) remembers a frame every {1 / rate:.3g} s "
            f"(policy.rate_hz {rate:g})")
    if slowest > fastest:
        raise VagnError(f"{where}: {what}, so at no speed does every frame find its past frame "
                        f"{lo:g}–{hi:g} m back within {memory.max_age_s:g} s: raise "
                        f"policy.rate_hz above {min_rate_hz(memory):.3g} (5 is the paper's), or "
                        "train a single-frame model (context.memory_m: 0)")
    band = (f"every frame finds its past frame between {slowest:.2g} and {fastest:.2g} m/s "
            f"(odometry on {st.odom_topic}; older than {st.odom_timeout_s:g} s: single-frame)")
    speeds = top_speeds(bundle)
    if not speeds:
        return [f"memory: {band}; the sets give no max_vel_x to compare"]
    beyond = {c or "default": v for c, v in speeds.items() if v > fastest + 1e-9}
    need = max(speeds.values()) / (hi - lo) if hi > lo else float("inf")
    if len(beyond) == len(speeds):
        slow = min(speeds.values())
        raise VagnError(f"{where}: {what}, so every frame finds its past frame only up to "
                        f"{fastest:.2g} m/s, and every set drives faster (max_vel_x ≥ "
                        f"{slow:g} m/s): raise policy.rate_hz to ≥ {slow / (hi - lo):.3g} "
                        f"(≥ {need:.3g} for every set), or train with a wider "
                        "context.memory_range_m")
    notes = [f"memory: {band}"]
    if beyond:
        notes.append("warning: faster than that, some frames run single-frame (no past frame "
                     f"in range): max_vel_x of {', '.join(f'{c} {v:g}' for c, v in beyond.items())}"
                     f" m/s; policy.rate_hz ≥ {need:.3g} would cover them")
    return notes


def _check_base(path: Path, lib: RuntimeLibrary) -> None:
    data = _read_yaml(path)
    if not isinstance(data, dict) or not isinstance(data.get(lib.namespace), dict):
        raise VagnError(f"{path}: needs the planner's namespace '{lib.namespace}'")
    costmap = data.get("local_costmap")
    if not isinstance(costmap, dict) or set(costmap) != {lib.inflation_layer}:
        raise VagnError(f"{path}: local_costmap must hold the inflation layer "
                        f"'{lib.inflation_layer}'")
    _checked(costmap[lib.inflation_layer], inflation_table(),
             f"{path}: local_costmap/{lib.inflation_layer}")


def _check_nav2(path: Path) -> None:
    data = _read_yaml(path)
    try:
        follow = data["controller_server"]["ros__parameters"]["FollowPath"]
        layers = data["local_costmap"]["local_costmap"]["ros__parameters"]
    except (KeyError, TypeError):
        raise VagnError(f"{path}: not a Nav2 parameter file (controller_server.ros__parameters."
                        "FollowPath and local_costmap.local_costmap.ros__parameters)") from None
    if not isinstance(follow, dict) or follow.get("plugin") != "dwb_core::DWBLocalPlanner":
        raise VagnError(f"{path}: FollowPath must be dwb_core::DWBLocalPlanner")
    if not isinstance(layers, dict) or len(layers) != 1:
        raise VagnError(f"{path}: the local costmap must hold one inflation layer")


def main(argv: Optional[List[str]] = None) -> int:
    """`python -m vagn.runtime.bundle BUNDLE`: bundle-check where the vagn CLI is not
    installed (the robot, from the bundle's python/ folder)."""
    import sys

    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1 or args[0].startswith("-"):
        print("usage: python -m vagn.runtime.bundle BUNDLE_DIR", file=sys.stderr)
        return 2
    try:
        print(check_bundle(args[0]).summary())
    except VagnError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
