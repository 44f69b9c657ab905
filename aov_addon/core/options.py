"""What a bake is asked to do, as frozen plain objects: made once at the edge (the command line's
arguments, the panel's properties) and handed down to the job layer (``blender/jobs.py``).

* ``KernelOptions``: δ (None: the scene's own), falloff, rule, quadrature nodes, compensation,
  levels of detail; the
  ``BakeSettings`` once δ is known.
* one target each: ``CameraTarget``, ``VertexTarget``, ``TextureTarget``. Outputs are files
  (``out``, ``preview``, ``save``) or Blender data (``image``, the vertex ``attribute``); ``replace``
  allows replacing an existing image or attribute of that name (files named on the command line are
  replaced: naming them is asking).

Each owns its defaults, so the command line, the panel and the tests agree on them. bpy is not
imported here.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from .kernel import DEFAULT_NODES
from .settings import DEFAULT_COMPENSATION, DEFAULT_LOD, BakeSettings

TARGETS = ("camera", "vertex", "texture")
# the GL paths a bake can run on (blender/gl_device.py): Blender's gpu module, a standalone
# moderngl context, or auto (moderngl where installed, else gpu)
DEVICES = ("auto", "gpu", "moderngl")


@dataclass(frozen=True)
class KernelOptions:
    delta: float | None = None          # None: the scene's AOV distance (custom property aov_delta)
    falloff: str = "linear"
    rule: str = "exact"
    nodes: int = DEFAULT_NODES
    compensation: str = DEFAULT_COMPENSATION
    more_deltas: tuple = ()             # up to three more δ, packed into G, B, A (camera, texture)
    lod: bool | str = DEFAULT_LOD       # occluder levels of detail (settings.LOD_MODES, core/lod.py)

    def every_settings(self, scene_delta: float | None = None) -> list[BakeSettings]:
        """``settings`` at δ and at each of ``more_deltas``."""
        first = self.settings(scene_delta)
        return [first] + [BakeSettings(d, self.falloff, self.rule, self.nodes, self.compensation, self.lod)
                          for d in self.more_deltas]

    def settings(self, scene_delta: float | None = None) -> BakeSettings:
        """The frozen ``BakeSettings`` with this δ, else ``scene_delta`` (raises SettingsError)."""
        from .errors import BakeError
        delta = self.delta if self.delta is not None else scene_delta
        if delta is None:
            raise BakeError("no --delta given and the scene has no AOV distance set; pass --delta in scene units")
        return BakeSettings(delta, self.falloff, self.rule, self.nodes, self.compensation, self.lod)


@dataclass(frozen=True)
class CameraTarget:
    camera: str | None = None           # camera object name; None: the scene's active camera
    width: int | None = None            # None: the scene's render resolution
    height: int | None = None
    sparse: int = 1                     # one pixel in sparse² computed, the rest upsampled
    out: Path | None = None             # an OpenEXR file
    preview: Path | None = None         # an 8-bit PNG of it
    image: str | None = None            # a Blender float image of that name
    replace: bool = False               # replace an existing image of that name
    check_cycles: int = 0               # > 0: also render Cycles AO at that many samples and compare
    error_map: Path | None = None       # where that comparison's error map goes (an OpenEXR)
    bent_normals: Path | None = None    # an OpenEXR of the bent normals (world space; the union rule)
    bent_image: str | None = None       # a Blender float image of them (the panel's Bent Normals)
    intensity: float = 1.0              # the occlusion scaled by this (core/grading.py)
    contrast: float = 1.0               # the graded accessibility to this power
    kind = "camera"


@dataclass(frozen=True)
class VertexTarget:
    objects: tuple = ()                 # receiving meshes: names, or Blender objects (the panel's selection)
    attribute: str = "AOV"
    domain: str = "POINT"               # POINT or CORNER
    mode: str = "point"                 # point: one sample at the vertex, as Cycles; area: face mean
    data_type: str = "FLOAT_COLOR"      # FLOAT_COLOR or BYTE_COLOR
    area_samples: int = 6
    replace: bool = False               # replace an existing attribute of that name
    save: Path | None = None            # write the baked scene to this new .blend
    check_cycles: int = 0               # > 0: also bake Cycles AO at that many samples and compare
    bent_attribute: str | None = None   # a colour attribute of the bent normals (world space; union rule)
    bent_space: str = "world"           # or "tangent" (CORNER domain): each corner's frame from a UV map
    bent_uv: str = ""                   # that UV map ("": each object's active render UV map)
    intensity: float = 1.0              # the occlusion scaled by this (core/grading.py)
    contrast: float = 1.0               # the graded accessibility to this power
    kind = "vertex"


@dataclass(frozen=True)
class TextureTarget:
    objects: tuple = ()                 # receiving meshes: names, or Blender objects
    uv: str = ""                        # "": each object's active render UV map
    size: int = 1024                    # width and height in texels
    margin: int = 16                    # texels
    supersample: int = 1                # samples per texel along each axis
    out: Path | None = None             # .exr (or .png) file
    preview: Path | None = None
    image: str | None = None            # a Blender image of that name
    replace: bool = False
    save: Path | None = None
    check_cycles: int = 0               # > 0: also bake Cycles AO at that many samples and compare
    error_map: Path | None = None       # where that comparison's error map goes (an OpenEXR)
    bent_normals: Path | None = None    # an OpenEXR of the bent normals (world space; the union rule)
    bent_image: str | None = None       # a Blender float image of them (the panel's Bent Normals)
    bent_space: str = "world"           # or "tangent": each texel's frame from the UV map's tangents
    intensity: float = 1.0              # the occlusion scaled by this (core/grading.py)
    contrast: float = 1.0               # the graded accessibility to this power
    kind = "texture"


Target = CameraTarget | VertexTarget | TextureTarget
