"""Rendering: headless MuJoCo (the black box), runtime textures, the torch proxy."""

from . import backend

# Must run before anything imports mujoco: MuJoCo binds its GL platform on import.
backend.configure()

from .contexts import track_physics  # noqa: E402
from .renderer import Renderer  # noqa: E402
from .scene_io import save_scene  # noqa: E402
from .textures import get_texture, set_texture, texture_names  # noqa: E402

__all__ = ["Renderer", "get_texture", "set_texture", "save_scene", "texture_names",
           "track_physics", "ProxyRenderer"]


def __getattr__(name):
    if name == "ProxyRenderer":  # imports torch: load only when asked for
        from .proxy import ProxyRenderer
        return ProxyRenderer
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
