"""MJCF model of the wheeled mobile robot (Huynh et al. 2017), found after any install."""
from __future__ import annotations

from pathlib import Path

#: Folder holding ``wmr.xml`` (robot only) and ``scene.xml`` (floor, light, robot).
MODEL_DIR = Path(__file__).resolve().parent
ROBOT_XML = MODEL_DIR / "wmr.xml"
SCENE_XML = MODEL_DIR / "scene.xml"

__all__ = ["MODEL_DIR", "ROBOT_XML", "SCENE_XML"]
