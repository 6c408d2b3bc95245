"""RF rendering: radar model, Warp ray tracer, IF synthesis and heatmaps. Takes plain arrays only."""

from rfworld.rf_render.grid import Axis, HeatmapGrids, ViewGrid, make_grids
from rfworld.rf_render.materials import DEFAULT_MATERIALS, Material, MaterialTable
from rfworld.rf_render.radar import (
    PRESETS,
    RadarConfig,
    RadarSpec,
    load_radar,
    radar_preset,
    radar_toml,
    validate_radar,
)
from rfworld.rf_render.rays import ray_directions
from rfworld.rf_render.renderer import (
    Heatmaps,
    RenderConfig,
    Renderer,
    RenderJob,
)
from rfworld.rf_render.scene import BodySequence, RadarPose, TriangleMesh

__all__ = [
    "DEFAULT_MATERIALS",
    "PRESETS",
    "RadarSpec",
    "load_radar",
    "radar_toml",
    "Axis",
    "BodySequence",
    "HeatmapGrids",
    "Heatmaps",
    "Material",
    "MaterialTable",
    "RadarConfig",
    "RadarPose",
    "RenderConfig",
    "RenderJob",
    "Renderer",
    "TriangleMesh",
    "ViewGrid",
    "make_grids",
    "radar_preset",
    "ray_directions",
    "validate_radar",
]
