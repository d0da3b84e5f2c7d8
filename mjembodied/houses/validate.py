"""Load and check a house folder, reading nothing outside it.

``validate(folder)`` checks that ``house.xml`` and ``house.json`` exist, that every file the
MJCF references (any ``file*`` attribute, through the ``<compiler>`` directories) resolves
inside the folder and exists, with no nested MJCF (``<include>``, ``<model>``); that every
room has the contract keys and a known type, every object the contract keys, a unique id, a
known category, a palette colour, and ``on`` / ``next_to`` that name objects of the house;
and that the geoms and textures an object names exist in the MJCF (and vice versa: every
``<id>.`` geom/texture belongs to a recorded object or room). Problems raise ``ValueError``
naming the file or object and the fix. Returns the house's :class:`HouseInfo` (the one class,
:mod:`mjembodied.env.house`: ``dir``, ``xml``, ``meta`` (house.json), typed ``rooms`` /
``objects``, ``model()``).
"""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from pathlib import Path

from ..env.house import HouseInfo
from ..errors import did_you_mean
from ..io import inside
from .categories import get as get_category
from .floorplan import ROOM_TYPES
from .palette import rgb

OBJECT_KEYS = ("id", "category", "color", "room", "pos", "bbox", "geoms", "textures", "on", "next_to")
ROOM_KEYS = ("id", "type", "polygon", "doors")
# MJCF elements whose ``file*`` attributes are resolved against a compiler directory
# (anything else with a ``file*`` attribute, e.g. ``<model file>``, against ``assetdir``)
_DIR_OF = {"mesh": "meshdir", "skin": "meshdir", "flexcomp": "meshdir", "texture": "texturedir",
           "hfield": "texturedir"}
# every MJCF attribute that names a file: ``file`` and the six cube-texture faces
_FILE_ATTRS = ("file", "fileright", "fileleft", "fileup", "filedown", "filefront", "fileback")


def validate(folder) -> HouseInfo:
    folder = Path(folder)
    if not folder.is_dir():
        raise ValueError(f"house folder {folder} does not exist (build one with "
                         "`mjembodied house build --seed S --out DIR`)")
    root = folder.resolve()
    xml_path, json_path = root / "house.xml", root / "house.json"
    for p in (xml_path, json_path):
        if not p.is_file():
            raise ValueError(f"{root} is not a house folder: {p.name} is missing")
    try:
        meta = json.loads(json_path.read_text())
    except json.JSONDecodeError as e:
        raise ValueError(f"{json_path}: invalid JSON ({e})") from None
    for key in ("rooms", "objects"):
        if not isinstance(meta.get(key), list):
            raise ValueError(f"{json_path}: needs a list under {key!r}")
    xroot = check_files(root, xml_path)
    names = {"geom": set(), "texture": set()}
    for el in xroot.iter():
        if el.tag in names and el.get("name"):
            names[el.tag].add(el.get("name"))
    ids = set()
    for i, r in enumerate(meta["rooms"]):
        missing = [k for k in ROOM_KEYS if k not in r]
        if missing:
            raise ValueError(f"{json_path.name}: rooms[{i}] lacks keys {missing}")
        if r["type"] not in ROOM_TYPES:
            hint = did_you_mean(r["type"], ROOM_TYPES)
            raise ValueError(f"{json_path.name}: room {r['id']!r} has unknown type {r['type']!r}"
                             + (f"; {hint}" if hint else "")
                             + f" Room types: {list(ROOM_TYPES)}")
    room_ids = {r["id"] for r in meta["rooms"]}
    for i, o in enumerate(meta["objects"]):
        missing = [k for k in OBJECT_KEYS if k not in o]
        if missing:
            raise ValueError(f"{json_path.name}: objects[{i}] lacks keys {missing}")
        oid = o["id"]
        try:
            get_category(o["category"])
            rgb(o["color"])
        except ValueError as e:
            raise ValueError(f"{json_path.name}: object {oid!r}: {e}") from None
        if o["room"] not in room_ids:
            raise ValueError(f"{json_path.name}: object {oid!r} is in unknown room {o['room']!r}")
        for kind, key in (("geom", "geoms"), ("texture", "textures")):
            for n in o[key]:
                if n not in names[kind]:
                    raise ValueError(f"{json_path.name}: object {oid!r} names {kind} {n!r}, which "
                                     f"{xml_path.name} does not define")
                if not n.startswith(oid + "."):
                    raise ValueError(f"{json_path.name}: object {oid!r}: {kind} {n!r} must be "
                                     f"prefixed with {oid + '.'!r}")
        if oid in ids:
            raise ValueError(f"{json_path.name}: two objects have the id {oid!r}; ids must be unique")
        ids.add(oid)
    for o in meta["objects"]:
        for ref in ([o["on"]] if o["on"] not in ("floor", "wall") else []) + list(o["next_to"]):
            if ref not in ids:
                hint = did_you_mean(ref, sorted(ids))
                raise ValueError(f"{json_path.name}: object {o['id']!r} refers to unknown object "
                                 f"{ref!r} in 'on'/'next_to'" + (f"; {hint}" if hint else "")
                                 + " ('on' is 'floor', 'wall' or an object id)")
    for kind in ("geom", "texture"):
        for n in names[kind]:
            prefix = n.split(".")[0]
            if "." in n and prefix not in ids and prefix not in room_ids:
                raise ValueError(f"{xml_path.name}: {kind} {n!r} belongs to no object or room "
                                 f"in {json_path.name}")
    return HouseInfo.from_dict(meta, root)


def check_files(folder, xml_path=None) -> ET.Element:
    """Check, reading nothing but the MJCF, that every file ``xml_path`` (default
    ``folder/house.xml``) names — any ``file*`` attribute, through the ``<compiler>``
    directories — resolves inside ``folder`` (no ``..``, no absolute path, no symlink out)
    and exists, and that it nests no other MJCF (``<include>``, ``<model>``). Raises
    ``ValueError`` naming the element and the fix; returns the parsed root element."""
    root = Path(folder).resolve()
    xml_path = Path(xml_path) if xml_path is not None else root / "house.xml"
    try:
        tree = ET.parse(xml_path)
    except ET.ParseError as e:
        raise ValueError(f"{xml_path}: invalid XML ({e})") from None
    xroot = tree.getroot()
    for tag in ("include", "model"):  # nested MJCF files could reach outside the folder
        if xroot.find(f".//{tag}") is not None:
            raise ValueError(f"{xml_path}: <{tag}> is not allowed in a house folder; inline its "
                             "contents into house.xml")
    comps = xroot.findall(".//compiler")
    if len(comps) > 1:
        raise ValueError(f"{xml_path}: {len(comps)} <compiler> elements; a house folder uses at most one")
    comp = comps[0] if comps else None
    dirs = {k: (comp.get(k) if comp is not None else None) or "" for k in ("assetdir", "meshdir", "texturedir")}
    for el in xroot.iter():
        for attr in _FILE_ATTRS:
            if not el.get(attr):
                continue
            base = dirs[_DIR_OF.get(el.tag, "assetdir")] or dirs["assetdir"]
            rel = str(Path(base) / el.get(attr)) if base else el.get(attr)
            try:
                target = inside(root, rel)
            except ValueError:
                raise ValueError(f"{xml_path.name}: <{el.tag} name={el.get('name')!r}> {attr} {rel!r} "
                                 f"points outside the house folder {root}; house files must live "
                                 "inside their folder") from None
            if not target.is_file():
                raise ValueError(f"{xml_path.name}: <{el.tag} name={el.get('name')!r}> refers to "
                                 f"missing {el.tag} file {rel!r} in {root}; rebuild the house or "
                                 "restore the file")
    return xroot
