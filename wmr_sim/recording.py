"""rerun recordings (.rrd) of closed-loop runs, and the ``replay`` command.

A recording holds, on the ``sim_time`` timeline (seconds of simulation; also
``step``, the control sample index):

``world/robot/<body>/{boxes,cylinders,spheres,capsules,ellipsoids}``
    The robot's visual geoms (MJCF group 2), read from ``plant.model``: type,
    size, position, orientation and colour in the body frame; logged static.
``world/robot/<body>``
    Each body's world pose per control sample (Transform3D), from
    ``trace.body_pos`` / ``trace.body_quat`` (run with ``record_bodies=True``).
    Without them the bodies keep their rest pose relative to the frame and
    ``world/robot`` follows the frame's planar pose ``trace.pose``.
``world/path``
    The ground path of the frame (LineStrips3D, static).
``plots/<wheel>/angle/{reference,odometer,true}``, ``plots/<wheel>/voltage``
    Per wheel: set point, odometer output, true wheel angle [rad] and terminal voltage [V].

Everything time-varying is sent in bulk with ``send_columns``: logging
costs a few milliseconds per run, not a call per sample. The file is written
to a temporary name and moved into place (no half-written recording).

References
----------
rerun-sdk 0.41 (``RecordingStream.send_columns``, ``Transform3D.columns``,
``Scalars.columns``); notes in ``API-NOTES.md`` section 2.
"""
from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
from pathlib import Path

import numpy as np

from .errors import ConfigError, ReplayError

__all__ = ["record_trace", "write_blueprint", "rerun_binary", "replay", "VISUAL_GROUP", "ReplayError"]

#: MJCF geom group of the visual geoms (robot_mjcf/wmr.xml, default class "visual").
VISUAL_GROUP = 2
WHEELS = ("left", "right")
#: rerun application id of every recording (blueprints apply per application).
APP_ID = "wmr-sim"


def _xyzw(q_wxyz: np.ndarray) -> np.ndarray:
    """MuJoCo quaternions (w, x, y, z) -> rerun's (x, y, z, w); any leading shape."""
    q = np.asarray(q_wxyz, dtype=float)
    return np.concatenate([q[..., 1:4], q[..., :1]], axis=-1)


def _geoms_by_body(m) -> dict[int, dict[str, dict[str, list]]]:
    """Visual geoms of each body, grouped by rerun primitive."""
    import mujoco
    G = mujoco.mjtGeom
    kinds = {int(G.mjGEOM_BOX): "boxes", int(G.mjGEOM_CYLINDER): "cylinders", int(G.mjGEOM_SPHERE): "spheres",
             int(G.mjGEOM_CAPSULE): "capsules", int(G.mjGEOM_ELLIPSOID): "ellipsoids"}
    out: dict[int, dict[str, dict[str, list]]] = {}
    for g in range(m.ngeom):
        if int(m.geom_group[g]) != VISUAL_GROUP:
            continue
        kind = kinds.get(int(m.geom_type[g]))
        if kind is None:          # planes, meshes, height fields: not in this robot
            continue
        b = int(m.geom_bodyid[g])
        d = out.setdefault(b, {}).setdefault(kind, {"size": [], "pos": [], "quat": [], "rgba": []})
        d["size"].append(np.array(m.geom_size[g]))
        d["pos"].append(np.array(m.geom_pos[g]))
        d["quat"].append(_xyzw(m.geom_quat[g]))
        d["rgba"].append(np.clip(np.round(np.array(m.geom_rgba[g]) * 255), 0, 255).astype(np.uint8))
    return out


_ARCH_CACHE: dict = {}


def _robot_archetypes(m, rr) -> list[tuple[int, str, object]]:
    """(body id, primitive kind, archetype) of every visual geom group of model ``m`` (cached per model)."""
    hit = _ARCH_CACHE.get(id(m))
    if hit is not None and hit[0] is m:
        return hit[1]
    out = [(b, kind, arch) for b, kinds in sorted(_geoms_by_body(m).items()) if b != 0
           for kind, arch in _archetypes(rr, kinds)]
    if len(_ARCH_CACHE) >= 8:
        _ARCH_CACHE.clear()
    _ARCH_CACHE[id(m)] = (m, out)
    return out


def _archetypes(rr, kinds: dict):
    for kind, d in kinds.items():
        size = np.array(d["size"])
        pos, quat, rgba = np.array(d["pos"]), np.array(d["quat"]), np.array(d["rgba"])
        if kind == "boxes":
            arch = rr.Boxes3D(half_sizes=size[:, :3], centers=pos, quaternions=quat, colors=rgba, fill_mode="solid")
        elif kind == "cylinders":      # MuJoCo: size = (radius, half-length) along local z, as rerun's
            arch = rr.Cylinders3D(lengths=2 * size[:, 1], radii=size[:, 0], centers=pos, quaternions=quat,
                                  colors=rgba, fill_mode="solid")
        elif kind == "capsules":
            arch = rr.Capsules3D(lengths=2 * size[:, 1], radii=size[:, 0], translations=pos, quaternions=quat,
                                 colors=rgba)
        elif kind == "spheres":
            r = size[:, 0]
            arch = rr.Ellipsoids3D(half_sizes=np.column_stack([r, r, r]), centers=pos, quaternions=quat,
                                   colors=rgba, fill_mode="solid")
        else:
            arch = rr.Ellipsoids3D(half_sizes=size[:, :3], centers=pos, quaternions=quat, colors=rgba,
                                   fill_mode="solid")
        yield kind, arch


def _entity(name: str, i: int) -> str:
    s = "".join(c if (c.isalnum() or c in "_-") else "_" for c in (name or ""))
    return s or f"body{i}"


def record_trace(path, trace, plant=None, name: str = "run", *, recording_id: str | None = None) -> Path:
    """Write the rerun recording of one run to ``path`` (.rrd).

    Parameters
    ----------
    path : path
        Output file (written atomically).
    trace : wmr_sim.loop.Trace
        The run; with ``record_bodies=True`` (MuJoCo plant) it carries the body poses.
    plant : MujocoPlant or None
        The plant the run used (its model's geoms make the 3D robot); None
        (e.g. the linear plant): only the plots and the path.
    name : str
        Recording name (also the default recording id).
    """
    import rerun as rr

    from .store import atomic_path

    t = np.asarray(trace.t, dtype=float)
    n = len(t)
    if n == 0:
        raise ConfigError("record_trace: the trace has no samples")
    steps = np.arange(n)
    rec = rr.RecordingStream(APP_ID, recording_id=recording_id or name)
    path = Path(path)
    with atomic_path(path, suffix=".rrd") as tmp:
        rec.save(str(tmp))           # the layout (2.5 ms a file) comes with `wmr-sim replay`: write_blueprint
        try:
            def index():
                return [rr.TimeColumn("step", sequence=steps), rr.TimeColumn("sim_time", duration=t)]

            rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
            pose = np.asarray(trace.pose, dtype=float)
            half = max(0.5, float(np.max(np.abs(pose[:, :2]))) + 0.3) if np.all(np.isfinite(pose)) else 1.0
            rec.log("world/ground", rr.Boxes3D(half_sizes=[[half, half, 0.0005]], centers=[[0.0, 0.0, -0.0005]],
                                               colors=[[60, 80, 100, 255]], fill_mode="solid"), static=True)
            strip = np.column_stack([pose[:, 0], pose[:, 1], np.full(n, 0.001)])
            rec.log("world/path", rr.LineStrips3D([strip], radii=0.002, colors=[[240, 200, 40, 255]]), static=True)
            if plant is not None and getattr(plant, "model", None) is not None:
                _log_robot(rec, rr, trace, plant, index)
            for w in WHEELS:
                rec.log(f"plots/{w}/voltage", rr.SeriesLines(names=f"{w} voltage"), static=True)
            for j, w in enumerate(WHEELS):
                for sub, arr in (("angle/reference", trace.ref), ("angle/odometer", trace.y),
                                 ("angle/true", trace.theta), ("voltage", trace.voltage)):
                    rec.send_columns(f"plots/{w}/{sub}", indexes=index(),
                                     columns=rr.Scalars.columns(scalars=np.asarray(arr, dtype=float)[:, j]))
        finally:
            rec.disconnect()          # flushes and writes the footer
    return path


_BLUEPRINT = None


def _blueprint():
    """Default layout: the robot in 3D beside the wheel angles and the voltages, on sim_time."""
    global _BLUEPRINT
    if _BLUEPRINT is None:
        import rerun.blueprint as rrb
        _BLUEPRINT = rrb.Blueprint(
            rrb.Horizontal(
                rrb.Spatial3DView(origin="world", name="robot"),
                rrb.Vertical(
                    rrb.TimeSeriesView(origin="plots/left/angle", name="left wheel angle [rad]"),
                    rrb.TimeSeriesView(origin="plots/right/angle", name="right wheel angle [rad]"),
                    rrb.TimeSeriesView(origin="plots", contents=["plots/left/voltage", "plots/right/voltage"],
                                       name="terminal voltage [V]"),
                ),
                column_shares=[3, 2],
            ),
            rrb.TimePanel(timeline="sim_time"),
            collapse_panels=True,
        )
    return _BLUEPRINT


def write_blueprint(path) -> Path:
    """Write the default viewer layout as a rerun blueprint (.rbl) for the ``wmr-sim`` recordings.

    ``rerun FILE.rrd layout.rbl`` opens a recording with it; ``wmr-sim replay`` does so itself.
    """
    path = Path(path)
    _blueprint().save(APP_ID, str(path))
    return path


def _log_robot(rec, rr, trace, plant, index) -> None:
    import mujoco
    m = plant.model
    names = [m.body(i).name for i in range(m.nbody)]
    have_poses = trace.body_pos is not None and trace.body_quat is not None
    if have_poses:
        bn = tuple(trace.body_names)
        if bn and bn != tuple(names):
            raise ConfigError(f"record_trace: the trace's bodies {list(bn)} are not the plant model's {names}")
        if trace.body_pos.shape[1] != m.nbody:
            raise ConfigError(f"record_trace: trace.body_pos has {trace.body_pos.shape[1]} bodies, "
                              f"the plant model {m.nbody}")
    else:
        # Rest pose of every body relative to the frame (from qpos0), the robot moved by the planar pose.
        d = mujoco.MjData(m)
        mujoco.mj_kinematics(m, d)
        pose = np.asarray(trace.pose, dtype=float)
        yaw = pose[:, 2]
        rec.send_columns("world/robot", indexes=index(), columns=rr.Transform3D.columns(
            translation=np.column_stack([pose[:, 0], pose[:, 1], np.zeros(len(yaw))]),
            quaternion=np.column_stack([np.zeros((len(yaw), 2)), np.sin(yaw / 2), np.cos(yaw / 2)])))
    archs = _robot_archetypes(m, rr)
    for b in sorted({b for b, _, _ in archs}):
        ent = f"world/robot/{_entity(names[b], b)}"
        for bb, kind, arch in archs:
            if bb == b:
                rec.log(f"{ent}/{kind}", arch, static=True)
        if have_poses:
            rec.send_columns(ent, indexes=index(), columns=rr.Transform3D.columns(
                translation=np.asarray(trace.body_pos[:, b], dtype=float),
                quaternion=_xyzw(trace.body_quat[:, b])))
        else:
            rec.log(ent, rr.Transform3D(translation=d.xpos[b].copy(),
                                        quaternion=_xyzw(d.xquat[b].copy())), static=True)


# -- replay -----------------------------------------------------------------------------------------
def rerun_binary() -> str:
    """Path of the native rerun CLI shipped in the rerun-sdk wheel (not the Python wrapper on PATH)."""
    try:
        import rerun_cli
        p = Path(rerun_cli.__file__).resolve().parent / ("rerun.exe" if os.name == "nt" else "rerun")
        if p.is_file() and os.access(p, os.X_OK):
            return str(p)
    except ImportError:
        pass
    w = shutil.which("rerun")
    if w:
        return w
    raise ReplayError("replay: the rerun viewer binary was not found (rerun-sdk's rerun_cli); "
                      "reinstall with pip install rerun-sdk")


def replay_command(path, web: bool = False, port: int = 9876, web_viewer_port: int = 9090,
                   blueprint=None) -> list[str]:
    """The rerun command line that opens ``path`` (web: served on 127.0.0.1 only), with a layout file."""
    exe = rerun_binary()
    files = [str(path)] + ([str(blueprint)] if blueprint is not None else [])
    if web:
        return [exe, "--serve-web", "--bind", "127.0.0.1", "--port", str(port),
                "--web-viewer-port", str(web_viewer_port), *files]
    return [exe, *files]


def _port(name: str, v: int) -> int:
    if not (0 <= v < 65536):
        raise ConfigError(f"--{name}: expected a TCP port in 0-65535, got {v}")
    return v


def replay(file, *, web: bool = False, port: int = 9876, web_viewer_port: int = 9090) -> int:
    """Open a recording in the rerun viewer (``web``: serve the web viewer on 127.0.0.1); its exit code."""
    p = Path(file)
    if not p.is_file():
        raise ConfigError(f"replay: recording not found: {p}")
    with open(p, "rb") as f:
        head = f.read(4)
    if head[:3] != b"RRF":
        raise ConfigError(f"replay: {p} is not a rerun recording (.rrd); got a file starting with {head!r}")
    port, wport = _port("port", port), _port("web-viewer-port", web_viewer_port)
    with tempfile.TemporaryDirectory(prefix="wmr-sim-replay-") as tmp:
        bp = write_blueprint(Path(tmp) / "wmr-sim.rbl")
        return _run_viewer(replay_command(p, web=web, port=port, web_viewer_port=wport, blueprint=bp),
                           web, port, wport, p)


def _run_viewer(cmd: list[str], web: bool, port: int, wport: int, p: Path) -> int:
    if web:
        print(f"serving {p} on http://127.0.0.1:{wport} (gRPC 127.0.0.1:{port}); "
              f"Ctrl-C to stop", file=sys.stderr, flush=True)
    try:
        proc = subprocess.Popen(cmd)
    except OSError as exc:
        raise ReplayError(f"replay: cannot start {cmd[0]}: {exc.strerror or exc}") from None

    def _term(signum, frame):     # `kill PID` of this command must not leave the viewer or server running
        raise KeyboardInterrupt

    old = None
    if threading.current_thread() is threading.main_thread():
        old = signal.signal(signal.SIGTERM, _term)
    try:
        return proc.wait()
    except KeyboardInterrupt:
        proc.terminate()
        try:
            proc.wait(5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        return 130
    finally:
        if old is not None:
            signal.signal(signal.SIGTERM, old)
