"""Loading the robot's MJCF model and resolving the named elements the code uses.

Code never indexes qpos by number: every address comes from a name here
(MuJoCo Menagerie convention). See ``robot_mjcf/README.md``.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import mujoco
import numpy as np

from robot_mjcf import SCENE_XML

from .errors import ModelError

WHEELS = ("left", "right")

#: Names that must exist in the model, by element type.
REQUIRED = {
    "body": ["frame", "left_motor", "right_motor", "left_wheel", "right_wheel",
             "left_odometer", "right_odometer", "caster_ball"],
    "joint": ["root", "left_wheel", "right_wheel", "left_odometer", "right_odometer",
              "left_odometer_slide", "right_odometer_slide", "caster_ball"],
    "actuator": ["left_wheel_motor", "right_wheel_motor"],
    "geom": ["left_tyre", "right_tyre", "left_odometer_wheel", "right_odometer_wheel", "caster_ball"],
}

_OBJ = {"body": mujoco.mjtObj.mjOBJ_BODY, "joint": mujoco.mjtObj.mjOBJ_JOINT,
        "actuator": mujoco.mjtObj.mjOBJ_ACTUATOR, "geom": mujoco.mjtObj.mjOBJ_GEOM}


def _silence_log_file() -> None:
    """Send MuJoCo warnings to stderr only, never to MUJOCO_LOG.TXT in the working directory."""
    try:
        c = mujoco.MjLogConfig.get()
        c.logto_file = False
        mujoco.MjLogConfig.set(c)
    except AttributeError:  # older MuJoCo without MjLogConfig
        pass


def load_spec(path: str | Path | None = None) -> mujoco.MjSpec:
    """Parse an MJCF file into an :class:`mujoco.MjSpec`, raising :class:`ModelError` on failure."""
    _silence_log_file()
    p = Path(path) if path is not None else SCENE_XML
    if p.is_dir():
        raise ModelError(f"MJCF model {p}: is a folder; expected an MJCF (.xml) scene file")
    if not p.is_file():
        raise ModelError(f"MJCF model: file not found: {p}")
    try:
        spec = mujoco.MjSpec.from_file(str(p))
    except Exception as exc:  # mujoco raises ValueError with the parser's message
        raise ModelError(f"MJCF model {p}: could not be parsed: {_one_line(exc)}") from None
    return spec


def compile_spec(spec: mujoco.MjSpec, source: str = "model") -> mujoco.MjModel:
    """Compile ``spec``; MuJoCo's error becomes a :class:`ModelError` naming ``source``.

    Compiling fails if a control callback is installed (API-NOTES: MuJoCo #1014,
    #1376), so any installed one is removed for the compile and put back after.
    """
    previous = mujoco.get_mjcb_control()
    mujoco.set_mjcb_control(None)
    try:
        return spec.compile()
    except Exception as exc:
        raise ModelError(f"MJCF model {source}: could not be compiled: {_one_line(exc)}") from None
    finally:
        mujoco.set_mjcb_control(previous)


@dataclass(frozen=True)
class RobotIndex:
    """Addresses of the named elements in one compiled model (per wheel: left, right)."""

    wheel_qpos: np.ndarray      # qpos address of each wheel hinge
    wheel_dof: np.ndarray       # dof address of each wheel hinge
    odo_qpos: np.ndarray        # qpos address of each odometer hinge
    odo_body: np.ndarray        # body id of each odometer wheel
    actuator: np.ndarray        # actuator id of each wheel motor
    root_qpos: int              # qpos address of the frame's free joint (x y z qw qx qy qz)
    root_dof: int
    frame_body: int
    wheel_radius: float         # tyre outer radius [m], from the tyre geom
    odometer_radius: float      # odometer wheel radius [m], from the odometer geom
    track_width: float          # distance between the wheel centres [m], from the body positions
    odometer_track: float = 0.0  # lateral distance between the odometer wheels [m], from the body positions


def check_names(m: mujoco.MjModel, source: str = "model") -> None:
    """Raise :class:`ModelError` listing every required named element missing from ``m``."""
    missing = [f"{kind} '{name}'" for kind, names in REQUIRED.items() for name in names
               if mujoco.mj_name2id(m, _OBJ[kind], name) < 0]
    if missing:
        raise ModelError(f"MJCF model {source}: missing required element(s): {', '.join(missing)}")


def index(m: mujoco.MjModel, source: str = "model") -> RobotIndex:
    """Resolve the named elements of ``m`` (raises :class:`ModelError` if any is missing)."""
    check_names(m, source)

    def jid(name):
        return mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)

    wheels = [jid(f"{w}_wheel") for w in WHEELS]
    odos = [jid(f"{w}_odometer") for w in WHEELS]
    root = jid("root")
    tyre = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "left_tyre")
    odo_geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "left_odometer_wheel")
    lb = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "left_wheel")
    rb = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "right_wheel")
    lo = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "left_odometer")
    ro = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "right_odometer")
    return RobotIndex(
        wheel_qpos=np.array([m.jnt_qposadr[j] for j in wheels]),
        wheel_dof=np.array([m.jnt_dofadr[j] for j in wheels]),
        odo_qpos=np.array([m.jnt_qposadr[j] for j in odos]),
        odo_body=np.array([lo, ro]),
        actuator=np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, f"{w}_wheel_motor") for w in WHEELS]),
        root_qpos=int(m.jnt_qposadr[root]),
        root_dof=int(m.jnt_dofadr[root]),
        frame_body=mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "frame"),
        wheel_radius=float(m.geom_size[tyre][0]),
        odometer_radius=float(m.geom_size[odo_geom][0]),
        track_width=float(abs(m.body_pos[lb][1] - m.body_pos[rb][1])),
        odometer_track=float(abs(m.body_pos[lo][1] - m.body_pos[ro][1])),
    )


def load_model(path: str | Path | None = None, *, timestep: float | None = None,
               edit: Callable[[mujoco.MjSpec], None] | None = None) -> tuple[mujoco.MjModel, RobotIndex]:
    """Load, optionally edit (``edit(spec)``, e.g. a mass change from a sweep) and compile the scene.

    Parameters
    ----------
    path : path, optional
        MJCF scene file; default ``robot_mjcf/scene.xml``.
    timestep : float, optional
        Physics timestep [s]; default the file's (1 ms).
    edit : callable, optional
        Called with the :class:`mujoco.MjSpec` before compiling.
    """
    spec = load_spec(path)
    source = str(path or SCENE_XML)
    if timestep is not None:
        if not (np.isfinite(timestep) and timestep > 0):
            raise ModelError(f"timestep: expected a finite time > 0 s, got {timestep!r}")
        spec.option.timestep = float(timestep)
    if edit is not None:
        edit(spec)
    m = compile_spec(spec, source)
    return m, index(m, source)


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())
