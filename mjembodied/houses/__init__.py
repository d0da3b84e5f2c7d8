"""Procedural indoor houses as MJCF scenes with textured meshes.

Quick use::

    import mjembodied.houses as houses
    house = houses.generate(seed=3)              # House (in memory)
    folder = house.save("out/house_3")           # house.xml, house.json, meshes/, textures/
    info = houses.load("eval_10000")             # a shipped house (validated HouseInfo)
    model = info.model()                         # plain mujoco.MjModel.from_xml_path
    houses.shipped()                             # names of the shipped houses
    houses.path(12345)                           # any seed: generated once, then cached

Seeds: train on ``TRAIN_SEEDS`` (0..9999), evaluate on ``EVAL_SEEDS`` (10000 and up); the
shipped houses ``eval_10000`` .. ``eval_10004`` (3, 4, 5, 6 and 8 rooms; see ``SHIPPED``) use
evaluation seeds and are rebuilt with ``mjembodied.houses.store.build_shipped()``. ``generate(seed, **options)`` takes
the options of :class:`HouseOptions` (``n_rooms``, ``ceiling_height``, texture sizes, and the
visual settings ``shadowsize`` (default 0), ``offsamples`` (default 0), ``cast_shadows``...).
Equal seed and options give a byte-identical folder. On-demand houses are cached under
``$MJEMBODIED_CACHE/houses`` or ``~/.cache/mjembodied/houses/<seed>-<options digest>-g<N>/``
(``N`` = ``GENERATOR_VERSION``, bumped whenever a seed would give a different house).

Stable facts for code built on the houses (robot tasks, navigation, proxy renderer):

* Units are metres; the floor top is z = 0 everywhere (a collision plane ``floor`` at z = 0,
  plus one visual floor slab per room whose top is z = 0); ceilings at
  ``ceiling_height`` (2.6 m default). The house rectangle starts at (0, 0).
* Static world: no joints, no free bodies. Every room and object is a jointless body.
* Collision: walls (boxes ``<room>.wall<k>``, full height, never above a door opening) and
  each object's box ``<id>.collision`` (its bounding box; rugs have none: robots drive over
  them) have contype = conaffinity = 1 and group 3 (not drawn by default). Visual geoms
  (meshes, ceiling, lamps) have contype = conaffinity = 0, group 0, so they never block a
  robot. Navigation can rasterise every collision box except ``floor`` whose z-range
  overlaps the robot's height.
* Names: object ``<id>`` (``<category>_<k>``) is body ``<id>`` with visual mesh geoms
  ``<id>.main`` (carries the object's palette colour) and ``<id>.accent``; their mesh,
  material and texture have the same names, so every texture belongs to exactly one object
  (attacks change one object and nothing else). Rooms: ``<room>.floor|walls|ceiling`` (own
  textures too), light ``<room>.light``, camera ``<room>.view`` (1 m high, fovy 60, facing
  most of the room's objects). Names never contain "/" (dm_control's separator).
* Rendering features used (what the proxy renderer must reproduce): mesh geoms with one 2D
  texture each via a material (specular = shininess = reflectance = 0), per-corner normals
  (hard box edges, smooth curved parts; the OBJ files carry per-corner normal and UV
  indices, which MuJoCo keeps), UVs that wrap (tiling);
  one spot light per room pointing down (cutoff 75°, exponent 1, attenuation 1 0 0.04, no
  specular; at most ``max_lights`` = 6 rooms, the largest, because the classic renderer
  draws only 8 OpenGL lights including the headlight) plus MuJoCo's headlight; one
  untextured emissive lamp box (``<room>.lamp``) under each ceiling; invisible group-3
  collision geoms. No skybox, no reflectance, no shadows by default. MuJoCo re-frames every
  mesh at its centroid and principal axes (``geom_pos``/``geom_quat`` compensate), so use
  ``data.geom_xpos``/``geom_xmat`` with ``model.mesh_vert``/``mesh_normal``, not the OBJ frame.
* ``house.json``: ``rooms`` [{id, type, polygon (4 corners of the wall centre-line
  rectangle, CCW), doors [{id, to, center, width, axis}]}]; ``objects`` [{id, category,
  color (palette name), room, pos (world position of the body: the base centre), bbox
  ([[xmin, ymin, zmin], [xmax, ymax, zmax]] world AABB), geoms, textures, on ("floor",
  "wall" or the supporting object's id), next_to (ids of the <= 4 nearest same-room
  objects within 0.3 m box to box, nearest first; never rugs, never an "on" pair; chairs,
  office chairs and nightstands always list the table / desk / bed they were placed at, so
  the relation is not always symmetric)}];
  plus ``doors`` (with both room ids and the opening height), ``bounds``, ``floor_z``,
  ``ceiling_height``, ``wall_thickness``, ``cameras``, ``palette``, ``seed``, ``options``.
"""

from .categories import CATEGORIES, ROOM_CONTENTS
from .floorplan import ROOM_TYPES
from .house import House, generate
from .options import HouseOptions
from .palette import PALETTE
from .show import show
from .store import EVAL_SEEDS, SHIPPED, TRAIN_SEEDS, cache_root, cached, load, path, shipped
from .validate import HouseInfo, validate

__all__ = ["generate", "House", "HouseOptions", "HouseInfo", "load", "path", "shipped",
           "cached", "cache_root", "validate", "show", "CATEGORIES", "ROOM_CONTENTS", "ROOM_TYPES",
           "PALETTE", "TRAIN_SEEDS", "EVAL_SEEDS", "SHIPPED"]
