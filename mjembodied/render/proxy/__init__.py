"""Differentiable torch proxy of MuJoCo's classic renderer (rasterize → interpolate →
texture → shade, after nvdiffrast). See :class:`ProxyRenderer`."""

from .gbuffer import GBuffer, RenderOutput
from .interp import PixelBarycentrics, barycentrics, interpolate
from .raster import Fragments, RasterSettings, rasterize
from .relight import LightingInputs
from .renderer import ProxyRenderer, ProxySettings
from .scene import CameraPose, GLCamera, SceneGeometry, SceneLights
from .shade import modulate, vertex_lighting
from .texture import MipPyramid, build_pyramid, sample, srgb_to_linear

__all__ = ["ProxyRenderer", "ProxySettings", "RasterSettings", "GBuffer", "RenderOutput",
           "CameraPose", "GLCamera", "SceneGeometry", "SceneLights", "Fragments",
           "PixelBarycentrics", "rasterize", "barycentrics", "interpolate", "build_pyramid",
           "sample", "srgb_to_linear", "MipPyramid", "vertex_lighting", "modulate",
           "LightingInputs"]
