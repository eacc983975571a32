"""Scene model, scene files and derived groove geometry (the single source of truth)."""

from scenes.loader import SceneError, load_scene
from scenes.model import (
    Camera,
    DirectionalLight,
    Grid,
    Groove,
    Material,
    Path,
    Plane,
    PointLight,
    Profile,
    Scene,
    Tolerance,
)

__all__ = [
    "Camera", "DirectionalLight", "Grid", "Groove", "Material", "Path", "Plane", "PointLight",
    "Profile", "Scene", "SceneError", "Tolerance", "load_scene",
]
