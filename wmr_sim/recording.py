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

``replay`` opens a recording in the native viewer, or (``web``) serves it and
the layout over HTTP on 127.0.0.1 to rerun's web viewer, which the rerun binary
hosts without its gRPC proxy (docs/replay.md: the address, SSH tunnels, idle CPU).
Every server it starts, the native viewer's included, listens on 127.0.0.1 only.
It reads each recording to its end first (:func:`read_recording`) and refuses a
truncated or damaged one; a merge never writes over one of its inputs.

References
----------
rerun-sdk 0.46.1 (``RecordingStream.send_columns``, ``Transform3D.columns``,
``Scalars.columns``); docs/replay.md (how the recordings are laid out and read back).
"""
from __future__ import annotations

import contextlib
import http.server
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
import warnings
from pathlib import Path
from urllib.parse import quote, urlencode

import numpy as np

from .errors import ConfigError, ReplayError

__all__ = ["record_trace", "merge_recordings", "check_merge_output", "read_recording", "write_blueprint",
           "rerun_binary", "replay", "serve_web", "native_viewer_command", "web_viewer_address",
           "VISUAL_GROUP", "ReplayError"]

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
            # built once: every series and body shares the two timelines
            timeline = [rr.TimeColumn("step", sequence=steps), rr.TimeColumn("sim_time", duration=t)]

            rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
            pose = np.asarray(trace.pose, dtype=float)
            half = max(0.5, float(np.max(np.abs(pose[:, :2]))) + 0.3) if np.all(np.isfinite(pose)) else 1.0
            rec.log("world/ground", rr.Boxes3D(half_sizes=[[half, half, 0.0005]], centers=[[0.0, 0.0, -0.0005]],
                                               colors=[[60, 80, 100, 255]], fill_mode="solid"), static=True)
            strip = np.column_stack([pose[:, 0], pose[:, 1], np.full(n, 0.001)])
            rec.log("world/path", rr.LineStrips3D([strip], radii=0.002, colors=[[240, 200, 40, 255]]), static=True)
            est = getattr(trace, "pose_est", None)
            if est is not None and np.all(np.isfinite(est)):   # the odometry estimate, from the start pose
                e = np.column_stack([est[:, 0] + pose[0, 0], est[:, 1] + pose[0, 1], np.full(n, 0.0015)])
                rec.log("world/odometry", rr.LineStrips3D([e], radii=0.0015, colors=[[230, 60, 200, 255]]),
                        static=True)
            if plant is not None and getattr(plant, "model", None) is not None:
                _log_robot(rec, rr, trace, plant, timeline)
            for w in WHEELS:
                rec.log(f"plots/{w}/voltage", rr.SeriesLines(names=f"{w} voltage"), static=True)
            for j, w in enumerate(WHEELS):
                for sub, arr in (("angle/reference", trace.ref), ("angle/odometer", trace.y),
                                 ("angle/true", trace.theta), ("voltage", trace.voltage)):
                    rec.send_columns(f"plots/{w}/{sub}", indexes=timeline,
                                     columns=rr.Scalars.columns(scalars=np.asarray(arr, dtype=float)[:, j]))
        finally:
            rec.disconnect()          # flushes and writes the footer
    return path


_BLUEPRINT = None


#: The 3D view's eye at the start, relative to the robot's frame body (which starts at the origin)
#: and following it: behind the robot's left, looking at its axle, about 1 m away, so that the
#: 0.2 m robot fills about a quarter of the view's width and a metre of path around it shows.
EYE_POSITION = (-0.55, -0.70, 0.45)
EYE_TARGET = (0.0, 0.0, 0.03)
#: The entity the 3D eye follows: the frame body's boxes (the viewer follows an entity that it
#: draws, not a bare transform; checked in rerun 0.46.1). The frame body moves per sample (or, without
#: body poses, its parent ``world/robot`` does). A model whose frame body has another name or no
#: box keeps the eye where it starts.
EYE_TRACKS = "/world/robot/frame/boxes"


def _blueprint(track: str = EYE_TRACKS):
    """Default layout: the robot in 3D beside the wheel angles and the voltages, on sim_time.

    The 3D eye starts framed on the robot and follows it (scroll to zoom out to the whole path);
    a combined recording (:func:`merge_recordings`) follows its first run's robot.
    """
    global _BLUEPRINT
    if _BLUEPRINT is None or track != EYE_TRACKS:
        import rerun.blueprint as rrb
        eye = rrb.EyeControls3D(position=EYE_POSITION, look_target=EYE_TARGET, eye_up=(0.0, 0.0, 1.0),
                                tracking_entity=track)
        bp = rrb.Blueprint(
            rrb.Horizontal(
                rrb.Spatial3DView(origin="world", name="robot", eye_controls=eye),
                rrb.Vertical(
                    rrb.TimeSeriesView(origin="plots/left/angle", name="left wheel angle [rad]"),
                    rrb.TimeSeriesView(origin="plots/right/angle", name="right wheel angle [rad]"),
                    rrb.TimeSeriesView(origin="plots", contents=["plots/left/voltage/**", "plots/right/voltage/**"],
                                       name="terminal voltage [V]"),
                ),
                column_shares=[3, 2],
            ),
            rrb.TimePanel(timeline="sim_time", state="collapsed"),
            collapse_panels=True,
        )
        if track != EYE_TRACKS:
            return bp
        _BLUEPRINT = bp
    return _BLUEPRINT


def write_blueprint(path, track: str = EYE_TRACKS) -> Path:
    """Write the default viewer layout as a rerun blueprint (.rbl) for the ``wmr-sim`` recordings.

    ``rerun FILE.rrd layout.rbl`` opens a recording with it; ``wmr-sim replay`` does so itself.
    """
    path = Path(path)
    _blueprint(track).save(APP_ID, str(path))
    return path


# -- several runs in one recording ------------------------------------------------------------------
#: Colours of the runs of a combined recording (paths, odometry traces, robot bodies), in order.
RUN_COLORS = ((31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189), (140, 86, 75),
              (227, 119, 194), (127, 127, 127))
_GEOM_KINDS = {"boxes": "Boxes3D", "cylinders": "Cylinders3D", "spheres": "Ellipsoids3D",
               "ellipsoids": "Ellipsoids3D", "capsules": "Capsules3D"}


def _run_label(name: str, i: int) -> str:
    return _entity(Path(name).stem, i)


def _merged_path(path: str, label: str) -> str | None:
    """Where an entity of one run goes in the combined recording (None: the shared world, kept once)."""
    parts = path.strip("/").split("/")
    if not parts or parts[0].startswith("__"):
        return None
    if parts[0] == "world":
        if len(parts) == 1 or parts[1] == "ground":
            return None
        return "/" + "/".join(["world", label] + parts[1:])
    if parts[0] == "plots" and len(parts) >= 3:           # plots/<wheel>/angle/<series>, plots/<wheel>/voltage
        return "/" + "/".join(parts[:3] + [label] + parts[3:])
    return "/" + "/".join([label] + parts)


def _combined_runs(chunks) -> list[str] | None:
    """The runs of a combined recording (None for a single run's): every recording of one run has the path
    ``world/path`` (:func:`record_trace`), and merging moves it to ``world/<label>/path``."""
    parts = [c.entity_path.strip("/").split("/") for c in chunks]
    if ["world", "path"] in parts:
        return None
    return sorted({q[1] for q in parts if len(q) == 3 and q[0] == "world" and q[2] == "path"}) or None


def merge_recordings(files, out, labels=None) -> tuple[Path, str]:
    """One recording of several runs of the same manoeuvre, side by side (written atomically to ``out``).

    Each run's robot, path and odometry trace go under ``world/<label>/`` (coloured per run:
    :data:`RUN_COLORS`), its series under ``plots/<wheel>/angle/<label>/...`` and
    ``plots/<wheel>/voltage/<label>``, all on the shared timelines, so one 3D view shows every
    robot and one plot every run. ``labels`` default to the file names. Returns the file and the
    entity the layout's eye should follow (the first run's frame).

    Refused (:class:`ReplayError`) before anything is written: an ``out`` that is one of the
    inputs (same path, symlink or hard link: :func:`check_merge_output`), and an input that is
    not a whole single-run recording (:func:`read_recording`; a combined one is a ConfigError).
    """
    import rerun as rr

    from .store import atomic_path, check_writable
    files = [Path(f) for f in files]
    if len(files) < 2:
        raise ConfigError(f"replay: merging needs at least two recordings, got {len(files)}")
    out = check_merge_output(files, out)
    check_writable(out)
    runs = []                                     # every input read to its end before the output is opened
    for f in files:
        chunks = read_recording(f)
        runs_in = _combined_runs(chunks)
        if runs_in is not None:
            raise ConfigError(f"replay: {f} is already a combined recording (runs {', '.join(runs_in)}); "
                              f"expected single-run recordings: give the runs' own files instead "
                              f"(reproduce writes them beside it)")
        runs.append(chunks)
    labels = list(labels) if labels is not None else [_run_label(f.name, i) for i, f in enumerate(files)]
    if len(set(labels)) != len(labels):
        labels = [f"{lab}_{i}" for i, lab in enumerate(labels)]
    rec = rr.RecordingStream(APP_ID, recording_id=f"merged-{out.stem}")
    with atomic_path(out, suffix=".rrd") as tmp:
        rec.save(str(tmp))
        try:
            rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
            ground_done = False
            for i, (chunks, label) in enumerate(zip(runs, labels)):
                color = [*RUN_COLORS[i % len(RUN_COLORS)], 255]
                geoms = set()
                for c in chunks:
                    ep = c.entity_path
                    if ep.strip("/") == "world/ground":
                        if not ground_done:
                            rec.send_chunks(c)
                        continue
                    new = _merged_path(ep, label)
                    if new is None:
                        continue
                    rec.send_chunks(c.with_entity_path(new))
                    kind = new.rsplit("/", 1)[-1]
                    if c.is_static and kind in _GEOM_KINDS and "/robot/" in new:
                        geoms.add((new, kind))
                ground_done = True
                # Colour per run: the path, the odometry trace and the robot's bodies (a colour override).
                for ent in (f"world/{label}/path", f"world/{label}/odometry"):
                    rec.log(ent, rr.LineStrips3D.from_fields(colors=[color]), static=True)
                for ent, kind in sorted(geoms):
                    rec.log(ent, getattr(rr, _GEOM_KINDS[kind]).from_fields(colors=[color]), static=True)
        finally:
            rec.disconnect()
    return out, f"/world/{labels[0]}/robot/frame/boxes"


def check_merge_output(files, out) -> Path:
    """``out`` as a Path if a merge may write it; :class:`ReplayError` if it is one of ``files``.

    The same file under any name counts: the same resolved path (``./a.rrd``, ``../x/a.rrd``, a
    symlink to it, a path through a symlinked folder) or the same inode and device (a hard link).
    A folder is refused too.
    """
    out = Path(out)
    if out.is_dir():
        raise ReplayError(f"replay: --merge {out}: expected the path of the .rrd file to write, got a folder")
    try:
        out_stat = os.stat(out)                   # follows symlinks: the file a write would replace
    except OSError:
        out_stat = None
    target = out.resolve()
    for f in files:
        f = Path(f)
        how = None
        if f.resolve() == target:
            if out.is_symlink():
                how = f"a symlink to it ({out} -> {target})"
            elif f.absolute() == out.absolute():
                how = "the same path"
            else:
                how = f"the same file by another path (both resolve to {target})"
        elif out_stat is not None:
            try:
                if os.path.samestat(out_stat, os.stat(f)):
                    how = f"a hard link to it (inode {out_stat.st_ino} on device {out_stat.st_dev})"
            except OSError:
                pass
        if how is not None:
            raise ReplayError(f"replay: --merge {out} would write over the input recording {f}: expected an "
                              f"output file that is none of the inputs, got {how}")
    return out


# -- reading a recording back, whole --------------------------------------------------------------
_ANSI = re.compile(r"\x1b\[[0-9;]*m")
#: A line of rerun's Rust log (``2026-01-01T00:00:00Z  WARN target: message``) at WARN or ERROR.
_RUST_PROBLEM = re.compile(r"^\S+\s+(WARN|ERROR)\s+(\S+?):\s+(.*)$")


@contextlib.contextmanager
def _stderr_to_text():
    """For the block, file descriptor 2 goes to a temporary file: rerun's Rust side logs its warnings
    there, not through Python. Yields a list that holds the captured text afterwards (nothing is
    captured when fd 2 cannot be duplicated)."""
    out: list[str] = []
    try:
        if sys.stderr is not None:
            sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError):
        yield out
        return
    with tempfile.TemporaryFile() as tmp:
        os.dup2(tmp.fileno(), 2)
        try:
            yield out
        finally:
            try:
                if sys.stderr is not None:
                    sys.stderr.flush()
            except (OSError, ValueError):
                pass
            os.dup2(saved, 2)
            os.close(saved)
            tmp.seek(0)
            out.append(tmp.read().decode("utf-8", "replace"))


def _one_line(msg) -> str:
    """rerun's message on one line, up to its first full stop (the rest is advice on rerun's API)."""
    text = " ".join(str(msg).split()).split(" File path:")[0]
    head, dot, _ = text.partition(". ")
    return head + ("." if dot else "")


def read_recording(path) -> list:
    """Every chunk of the recording at ``path``, read to its end with rerun's own reader
    (``rerun.chunk.RrdReader``); :class:`ReplayError` unless it is whole.

    Whole means: rerun decodes the file to its end with no error, no ``RerunWarning`` and no WARN
    or ERROR in rerun's log (captured from file descriptor 2), it holds a recording, and its
    footer's manifest counts as many chunks as were decoded. A truncated file has no footer:
    rerun 0.46 then warns ("RRD file has no footer/manifest", a ``RerunWarning``), logs
    "Ignoring the incomplete last message of a truncated RRD: N bytes at byte offset K" and
    returns the chunks before the cut; a damaged one raises (e.g. an lz4 codec error). The
    ``RerunWarning`` comes with every read; the log line only once per process for a given cut
    (and not at all with ``RUST_LOG=error``), so it only adds detail to the message.
    Warnings that are not rerun's pass through; so does other text written to fd 2 meanwhile.
    The format has no checksum: a byte changed inside compressed data may decode to other
    values without any error (about a quarter of single-byte changes did, here).
    """
    from rerun.chunk import RrdReader
    from rerun.error_utils import RerunWarning

    p = _check_recording(Path(path))
    problems: list[str] = []
    no_manifest = None
    chunks = None
    with warnings.catch_warnings(record=True) as caught, _stderr_to_text() as logged:
        warnings.simplefilter("always")
        try:
            reader = RrdReader(str(p))
            chunks = reader.stream().to_chunks()
            try:
                n_manifest = len(reader.store())
            except Exception as exc:            # no footer (rerun has warned about it when opening)
                no_manifest = _one_line(exc)
            else:
                if n_manifest != len(chunks):
                    problems.append(f"its footer lists {n_manifest} chunks, {len(chunks)} were decoded")
        except Exception as exc:                  # a damaged or foreign stream, no recording in it
            problems.append(_one_line(exc))
    for w in reversed(caught):
        if issubclass(w.category, RerunWarning):
            problems.insert(0, _one_line(w.message))
    for w in caught:
        if not issubclass(w.category, RerunWarning):
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    if no_manifest is not None and not any("footer" in q for q in problems):
        problems.append(no_manifest)
    rest = []
    for line in (logged[0] if logged else "").splitlines(keepends=True):
        m = _RUST_PROBLEM.match(_ANSI.sub("", line).strip())
        if m:
            problems.append(f"{m.group(1)} {m.group(2)}: {m.group(3)}")
        else:
            rest.append(line)
    if rest and sys.stderr is not None:
        sys.stderr.write("".join(rest))
        sys.stderr.flush()
    if problems:
        seen = list(dict.fromkeys(problems))
        raise ReplayError(f"replay: {p} is truncated or damaged ({p.stat().st_size} bytes): expected a whole rerun "
                          f"recording that rerun's reader decodes to its end without warnings, got: "
                          f"{'; '.join(seen)}; record the run again")
    return chunks


def _log_robot(rec, rr, trace, plant, timeline) -> None:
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
        rec.send_columns("world/robot", indexes=timeline, columns=rr.Transform3D.columns(
            translation=np.column_stack([pose[:, 0], pose[:, 1], np.zeros(len(yaw))]),
            quaternion=np.column_stack([np.zeros((len(yaw), 2)), np.sin(yaw / 2), np.cos(yaw / 2)])))
    archs = _robot_archetypes(m, rr)
    for b in sorted({b for b, _, _ in archs}):
        ent = f"world/robot/{_entity(names[b], b)}"
        for bb, kind, arch in archs:
            if bb == b:
                rec.log(f"{ent}/{kind}", arch, static=True)
        if have_poses:
            rec.send_columns(ent, indexes=timeline, columns=rr.Transform3D.columns(
                translation=np.asarray(trace.body_pos[:, b], dtype=float),
                quaternion=_xyzw(trace.body_quat[:, b])))
        else:
            rec.log(ent, rr.Transform3D(translation=d.xpos[b].copy(),
                                        quaternion=_xyzw(d.xquat[b].copy())), static=True)


# -- replay -----------------------------------------------------------------------------------------
#: Name under which ``replay --web`` serves the layout (blueprint) beside the recording.
BLUEPRINT_NAME = "wmr-sim.rbl"
#: How long ``replay --web`` waits for the rerun web viewer to listen before giving up [s].
START_TIMEOUT_S = 30.0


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


#: Where the native viewer's own server listens: rerun binds 0.0.0.0 unless told, and with a fixed
#: port it streams the recording into whatever process already listens there ("Assuming it's a
#: Rerun Viewer"); ``auto`` starts a new viewer, on 9876 if free, else on a free port.
NATIVE_VIEWER_LISTEN = ("--bind", "127.0.0.1", "--port", "auto")


def replay_command(path, blueprint=None) -> list[str]:
    """The rerun binary and what the native viewer opens: ``path`` and the layout file.

    Not a command to run as it is (rerun would listen on 0.0.0.0): :func:`native_viewer_command`
    adds where the viewer listens, and is what ``replay`` starts.
    """
    return [rerun_binary(), str(path)] + ([str(blueprint)] if blueprint is not None else [])


def native_viewer_command(path, blueprint=None) -> list[str]:
    """The rerun command line that opens ``path`` (and a layout file) in the native viewer.

    The viewer's server (for SDK connections; replay does not use it) listens on 127.0.0.1 only,
    on a port no other process holds (:data:`NATIVE_VIEWER_LISTEN`).
    """
    cmd = replay_command(path, blueprint)
    return [cmd[0], *NATIVE_VIEWER_LISTEN, *cmd[1:]]


def web_viewer_command(sources, web_viewer_port: int) -> list[str]:
    """rerun hosting only its web viewer (HTML and Wasm) on 127.0.0.1:``web_viewer_port``.

    Given only http:// sources, ``rerun --serve-web`` starts no gRPC proxy: the page loads the
    files itself. (With a file path it starts a gRPC proxy that keeps a core 50-100 % busy
    while idle; see docs/replay.md.)
    """
    return [rerun_binary(), "--serve-web", "--bind", "127.0.0.1", "--web-viewer-port", str(web_viewer_port),
            *[str(s) for s in sources]]


def web_viewer_address(web_viewer_port: int, sources, renderer: str | None = "webgl") -> str:
    """The web viewer's address that opens ``sources`` (http URLs of .rrd / .rbl files).

    ``renderer="webgl"``: WebGL works everywhere, software rendering (SwiftShader) included;
    WebGPU has no adapter on a machine without a GPU. None: the viewer's own choice.
    """
    q = [("url", str(s)) for s in sources] + ([("renderer", renderer)] if renderer else [])
    return f"http://127.0.0.1:{int(web_viewer_port)}/?{urlencode(q, quote_via=quote)}"


def _port(name: str, v: int) -> int:
    if not (0 <= v < 65536):
        raise ConfigError(f"--{name}: expected a TCP port in 0-65535, got {v}")
    return v


def _check_recording(p: Path) -> Path:
    """``p`` if it is a file that starts like a rerun recording (its first bytes only)."""
    if not p.is_file():
        raise ConfigError(f"replay: recording not found: {p}")
    with open(p, "rb") as f:
        head = f.read(4)
    if head[:3] != b"RRF":
        raise ConfigError(f"replay: {p} is not a rerun recording (.rrd); got a file starting with {head!r}")
    return p


def replay(file, *, web: bool = False, port: int = 9876, web_viewer_port: int = 9090,
           open_browser: bool = False, merge=None) -> int:
    """Open a recording in the rerun viewer; its exit code (130 after Ctrl-C or SIGTERM).

    ``web``: serve it to rerun's web viewer instead, everything on 127.0.0.1 only: the
    recording and the layout over HTTP on ``port``, the viewer page on ``web_viewer_port``
    (0: a free port for either). The viewer's address goes to stdout, one line;
    ``open_browser`` also opens it in the default browser.

    ``file`` may be a list of recordings: they are combined side by side
    (:func:`merge_recordings`) and shown together; with ``merge`` the combined recording is
    written there and no viewer is started (never over one of the inputs).

    Every recording is read to its end first (:func:`read_recording`): a truncated or damaged
    one is refused before it is merged, served or shown.
    """
    files = [file] if isinstance(file, (str, os.PathLike)) else list(file)
    if merge is not None:
        out, _ = merge_recordings(files, merge)
        print(f"wrote {out} ({len(files)} runs)")
        return 0
    port, wport = _port("port", port), _port("web-viewer-port", web_viewer_port)
    if open_browser and not web:
        raise ConfigError("replay: --open opens the web viewer's address in a browser; it needs --web")
    with tempfile.TemporaryDirectory(prefix="wmr-sim-replay-") as tmp:
        if len(files) > 1:
            p, track = merge_recordings(files, Path(tmp) / "combined.rrd")
            bp = write_blueprint(Path(tmp) / BLUEPRINT_NAME, track)
        else:
            p = Path(files[0])
            read_recording(p)
            bp = write_blueprint(Path(tmp) / BLUEPRINT_NAME)
        if web:
            return _serve_web([p], bp, port=port, web_viewer_port=wport, open_browser=open_browser)
        return _run_until_stopped(_start(native_viewer_command(p, blueprint=bp)))


def _start(cmd: list[str], **kw) -> subprocess.Popen:
    try:
        return subprocess.Popen(cmd, **kw)
    except OSError as exc:
        raise ReplayError(f"replay: cannot start {cmd[0]}: {exc.strerror or exc}") from None


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def _run_until_stopped(proc: subprocess.Popen, on_ready=None) -> int:
    """Wait for ``proc``; Ctrl-C or SIGTERM of this process stops it (exit code 130)."""
    def _term(signum, frame):     # `kill PID` of this command must not leave the viewer or server running
        raise KeyboardInterrupt

    old = None
    if threading.current_thread() is threading.main_thread():
        old = signal.signal(signal.SIGTERM, _term)
    try:
        if on_ready is not None:
            on_ready()
        return proc.wait()
    except KeyboardInterrupt:
        return 130
    finally:
        _stop(proc)
        if old is not None:
            signal.signal(signal.SIGTERM, old)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _claim(port: int, option: str) -> int:
    """``port`` on 127.0.0.1 if nothing listens there (0: a free one), else a ReplayError naming ``option``."""
    if port == 0:
        return _free_port()
    with socket.socket() as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError as exc:
            raise ReplayError(f"replay: 127.0.0.1:{port} is taken ({exc.strerror or exc}); choose another "
                              f"with {option} (0: any free port)") from None
    return port


def _listening(port: int) -> bool:
    with socket.socket() as s:
        s.settimeout(0.5)
        return s.connect_ex(("127.0.0.1", port)) == 0


class _FileHandler(http.server.BaseHTTPRequestHandler):
    """GET/HEAD of a fixed set of files, for the web viewer's page on another port of this machine.

    Answers only requests addressed to this machine by name (Host 127.0.0.1, localhost or [::1]:
    no DNS rebinding), and lets only the viewer's page read across origins (CORS), so another web
    page open in the same browser cannot read the recording.
    """
    server_version = "wmr-sim-replay"
    protocol_version = "HTTP/1.1"
    files: dict[str, Path] = {}
    hosts: frozenset = frozenset()
    origins: frozenset = frozenset()

    def log_message(self, format, *args):     # quiet: the terminal shows the address and Ctrl-C only
        pass

    def _refuse(self, code: int, why: str) -> None:
        body = (why + "\n").encode()
        self.send_response(code)
        self.send_header("Content-Type", "text/plain; charset=utf-8")
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        if self.command != "HEAD":
            self.wfile.write(body)

    def _allowed(self) -> bool:
        if self.headers.get("Host", "").lower() not in self.hosts:
            self._refuse(403, "wrong host")
            return False
        origin = self.headers.get("Origin")
        if origin is not None and origin not in self.origins:
            self._refuse(403, "origin not allowed")
            return False
        return True

    def _cors(self) -> None:
        origin = self.headers.get("Origin")
        if origin is not None:
            self.send_header("Access-Control-Allow-Origin", origin)
            self.send_header("Vary", "Origin")

    def do_OPTIONS(self):
        if not self._allowed():
            return
        self.send_response(204)
        self._cors()
        self.send_header("Access-Control-Allow-Methods", "GET, HEAD")
        self.send_header("Access-Control-Allow-Headers", "*")
        self.send_header("Content-Length", "0")
        self.end_headers()

    def do_HEAD(self):
        self.do_GET()

    def do_GET(self):
        if not self._allowed():
            return
        f = self.files.get(self.path.split("?", 1)[0])
        if f is None:
            self._refuse(404, "not found")
            return
        try:
            fh = open(f, "rb")
        except OSError:
            self._refuse(404, "not found")
            return
        with fh:
            size = os.fstat(fh.fileno()).st_size
            self.send_response(200)
            self._cors()
            self.send_header("Content-Type", "application/octet-stream")
            self.send_header("Content-Length", str(size))
            self.send_header("Cache-Control", "no-store")
            self.end_headers()
            if self.command != "HEAD":
                try:
                    shutil.copyfileobj(fh, self.wfile, 1 << 16)
                except (BrokenPipeError, ConnectionResetError):
                    pass


class FileServer:
    """Read-only HTTP server of fixed files on 127.0.0.1:``port`` (0: a free port), in a thread.

    ``viewer_port``: the port of the page allowed to read them across origins (the web viewer).
    """

    HOSTNAMES = ("127.0.0.1", "localhost", "[::1]")

    def __init__(self, files: dict[str, Path], port: int, viewer_port: int = 0):
        names = {"/" + quote(name): Path(path) for name, path in files.items()}
        try:
            httpd = http.server.ThreadingHTTPServer(("127.0.0.1", port), _FileHandler, bind_and_activate=True)
        except OSError as exc:
            raise ReplayError(f"replay: cannot serve the recording on 127.0.0.1:{port} ({exc.strerror or exc}); "
                              f"choose another port with --port (0: any free port)") from None
        self.port = httpd.server_address[1]
        httpd.RequestHandlerClass = type("Handler", (_FileHandler,), {
            "files": names, "hosts": frozenset(f"{h}:{self.port}" for h in self.HOSTNAMES)})
        self._httpd = httpd
        self.allow_viewer(viewer_port)
        httpd.daemon_threads = True
        self._thread = threading.Thread(target=httpd.serve_forever, kwargs={"poll_interval": 0.5},
                                        name="wmr-sim-replay-http", daemon=True)
        self._thread.start()

    def allow_viewer(self, viewer_port: int) -> None:
        """Let the page served on ``viewer_port`` of this machine read the files (CORS)."""
        self._httpd.RequestHandlerClass.origins = frozenset(f"http://{h}:{viewer_port}" for h in self.HOSTNAMES)

    def url(self, name: str) -> str:
        return f"http://127.0.0.1:{self.port}/{quote(name)}"

    def close(self) -> None:
        self._httpd.shutdown()
        self._httpd.server_close()
        self._thread.join(5)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def serve_web(files, blueprint=None, *, port: int = 9876, web_viewer_port: int = 9090,
              open_browser: bool = False, out=None) -> int:
    """Serve recordings (and a layout) to rerun's web viewer on 127.0.0.1 until Ctrl-C or SIGTERM.

    ``files`` (.rrd) and ``blueprint`` (.rbl) are served read-only over HTTP on ``port``; the rerun
    binary hosts only its web viewer on ``web_viewer_port`` (no gRPC proxy), whose page loads them.
    Prints the viewer's address to ``out`` (stdout) once the page is served, and opens it with
    ``open_browser``. Returns 130 when stopped, else the viewer's exit code. A recording that is
    not whole (:func:`read_recording`) is refused before anything is served.
    """
    files = [Path(f) for f in files]
    for f in files:
        read_recording(f)
    return _serve_web(files, blueprint, port=port, web_viewer_port=web_viewer_port, open_browser=open_browser,
                      out=out)


def _serve_web(files, blueprint=None, *, port: int, web_viewer_port: int, open_browser: bool = False,
               out=None) -> int:
    """:func:`serve_web` of recordings already read whole."""
    served: dict[str, Path] = {}
    for f in files:
        name = f.name if f.name not in served else f"{len(served)}-{f.name}"
        served[name] = f
    if blueprint is not None:
        served[BLUEPRINT_NAME] = Path(blueprint)
    if port != 0 and port == web_viewer_port:
        raise ConfigError(f"replay: --port and --web-viewer-port are both {port}; they must differ")
    with FileServer(served, port) as fs:
        wport = _claim(web_viewer_port, "--web-viewer-port")
        fs.allow_viewer(wport)
        sources = [fs.url(name) for name in served]
        address = web_viewer_address(wport, sources)
        env = dict(os.environ, RUST_LOG=os.environ.get("RUST_LOG", "warn"))
        proc = _start(web_viewer_command(sources, wport), env=env, stdin=subprocess.DEVNULL)

        def ready():
            t = time.monotonic()
            while not _listening(wport):
                if proc.poll() is not None:
                    raise ReplayError(f"replay: the rerun web viewer exited with code {proc.returncode} before "
                                      f"serving on 127.0.0.1:{wport}")
                if time.monotonic() - t > START_TIMEOUT_S:
                    raise ReplayError(f"replay: the rerun web viewer did not listen on 127.0.0.1:{wport} "
                                      f"within {START_TIMEOUT_S:.0f} s")
                time.sleep(0.05)
            print(address, file=out or sys.stdout, flush=True)
            print(f"serving {', '.join(str(f) for f in files)} on 127.0.0.1 (viewer :{wport}, files :{fs.port}); "
                  f"from another machine: ssh -N -L {wport}:127.0.0.1:{wport} -L {fs.port}:127.0.0.1:{fs.port} "
                  f"HOST, then open the address; Ctrl-C to stop", file=sys.stderr, flush=True)
            if open_browser:
                import webbrowser
                if not webbrowser.open(address):
                    print("replay: no browser found to open the address; open it yourself", file=sys.stderr,
                          flush=True)

        return _run_until_stopped(proc, on_ready=ready)
