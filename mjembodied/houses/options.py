"""Generator options: one frozen dataclass with documented defaults (CPU-friendly visuals)."""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, fields


@dataclass(frozen=True)
class HouseOptions:
    """Everything that changes a generated house besides the seed.

    Visual defaults are chosen for CPU (llvmpipe) rendering: no shadow map
    (``shadowsize=0``, lights do not cast shadows) and no offscreen MSAA (``offsamples=0``);
    a 224x224 egocentric frame then costs a few ms. Set ``shadowsize=1024, cast_shadows=True``
    for nicer pictures at ~3x the cost.

    Attributes:
        n_rooms: rooms in the house, 3..8; ``None`` draws it from the seed.
        ceiling_height: floor-to-ceiling height, m (the robot camera sits at 1.0 m, fov 60°).
        wall_thickness: full thickness of interior walls, m.
        object_texture_size: side of each object's square textures, px.
        room_texture_size: side of each floor / wall / ceiling texture, px.
        shadowsize: ``<quality shadowsize>``; 0 disables the shadow map.
        offsamples: ``<quality offsamples>`` (offscreen MSAA samples); 0 disables MSAA.
        cast_shadows: whether the ceiling lights cast shadows (needs ``shadowsize > 0``).
        light_diffuse: diffuse intensity of each room's ceiling spot light.
        headlight_ambient / headlight_diffuse: MuJoCo's camera headlight (grey levels).
        ceiling: build ceilings (visual only; they never block the robot).
        max_lights: at most this many rooms get a spot light (the largest rooms first).
            MuJoCo's classic renderer draws only 8 OpenGL lights, the headlight included;
            the default 6 leaves one for a robot. Without shadows light passes through walls,
            so an unlit small room is still lit by its neighbours' lights.
    """

    n_rooms: int | None = None
    ceiling_height: float = 2.6
    wall_thickness: float = 0.12
    object_texture_size: int = 64
    room_texture_size: int = 128
    shadowsize: int = 0
    offsamples: int = 0
    cast_shadows: bool = False
    light_diffuse: float = 0.55
    headlight_ambient: float = 0.3
    headlight_diffuse: float = 0.3
    ceiling: bool = True
    max_lights: int = 6

    def __post_init__(self):
        if self.n_rooms is not None and not (isinstance(self.n_rooms, int) and 3 <= self.n_rooms <= 8):
            raise ValueError(f"n_rooms must be an int in 3..8 or None, got {self.n_rooms!r}")
        if not 2.2 <= self.ceiling_height <= 4.0:
            raise ValueError(f"ceiling_height must be in 2.2..4.0 m, got {self.ceiling_height}")
        if not 0.04 <= self.wall_thickness <= 0.4:
            raise ValueError(f"wall_thickness must be in 0.04..0.4 m, got {self.wall_thickness}")
        for name in ("object_texture_size", "room_texture_size"):
            v = getattr(self, name)
            if not (isinstance(v, int) and 8 <= v <= 1024 and v & (v - 1) == 0):
                raise ValueError(f"{name} must be a power of two in 8..1024, got {v!r}")
        if not (isinstance(self.max_lights, int) and 0 <= self.max_lights <= 7):
            raise ValueError(f"max_lights must be an int in 0..7 (OpenGL draws 8 lights, one is "
                             f"the headlight), got {self.max_lights!r}")
        if self.shadowsize < 0 or self.offsamples < 0:
            raise ValueError("shadowsize and offsamples must be >= 0")
        if self.cast_shadows and self.shadowsize == 0:
            raise ValueError("cast_shadows=True needs a shadow map: also set shadowsize (e.g. 1024)")

    @classmethod
    def make(cls, **kw) -> "HouseOptions":
        """Options from keyword arguments, naming any unknown option and its closest match."""
        known = {f.name for f in fields(cls)}
        for k in kw:
            if k not in known:
                from ..errors import did_you_mean
                hint = did_you_mean(k, sorted(known))
                raise ValueError(f"unknown house option {k!r}"
                                 + (f"; {hint}" if hint else "")
                                 + f" Options: {sorted(known)}")
        return cls(**kw)

    def to_dict(self) -> dict:
        return asdict(self)

    def digest(self) -> str:
        """Short stable hash of the options (used in cache folder names and the RNG seed)."""
        blob = json.dumps(self.to_dict(), sort_keys=True).encode()
        return hashlib.sha256(blob).hexdigest()[:12]
