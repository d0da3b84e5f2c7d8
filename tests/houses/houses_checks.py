"""House checks shared by the fast and the slow tests; each raises AssertionError with context."""

from __future__ import annotations

import collections
import itertools

import mujoco
import numpy as np

from houses_geometry import connected
from mjembodied.houses import CATEGORIES, PALETTE, ROOM_CONTENTS, ROOM_TYPES
from mjembodied.houses.palette import hue_matches
from mjembodied.render import Renderer

CONTRACT_OBJECT_KEYS = {"id", "category", "color", "room", "pos", "bbox", "geoms", "textures", "on", "next_to"}
CONTRACT_ROOM_KEYS = {"id", "type", "polygon", "doors"}
CONTRACT_DOOR_KEYS = {"id", "to", "center", "width", "axis"}


def names(model, obj) -> list[str]:
    n = {"geom": model.ngeom, "texture": model.ntex, "material": model.nmat, "body": model.nbody}[obj]
    getter = {"geom": model.geom, "texture": model.texture, "material": model.material, "body": model.body}[obj]
    return [getter(i).name for i in range(n)]


def check_structure(b) -> None:
    meta, model = b.meta, b.model
    assert 3 <= len(meta["rooms"]) <= 8, b
    assert {r["type"] for r in meta["rooms"]} <= set(ROOM_TYPES)
    assert model.njnt == 0, f"{b}: the house must be a static world (found {model.njnt} joints)"
    for r in meta["rooms"]:
        assert set(r) == CONTRACT_ROOM_KEYS and len(r["polygon"]) == 4, (b, sorted(r))
        assert r["doors"], f"{b}: room {r['id']} has no door"
        assert all(set(d) == CONTRACT_DOOR_KEYS for d in r["doors"]), (b, r["id"])
    for o in meta["objects"]:
        assert set(o) == CONTRACT_OBJECT_KEYS, (b, o["id"], sorted(o))
        assert o["category"] in CATEGORIES and o["color"] in PALETTE
    geoms = names(model, "geom")
    floor = geoms.index("floor")
    assert model.geom_type[floor] == mujoco.mjtGeom.mjGEOM_PLANE and abs(model.geom_pos[floor][2]) < 1e-9


def check_mapping(b) -> None:
    """house.json ↔ MJCF geoms / textures, both ways; every texture belongs to one object."""
    model, meta = b.model, b.meta
    geoms, textures = names(model, "geom"), names(model, "texture")
    room_ids = {r["id"] for r in meta["rooms"]}
    owner_geom, owner_tex = {}, {}
    for o in meta["objects"]:
        for g in o["geoms"]:
            assert g in geoms, (b, o["id"], g)
            assert g not in owner_geom, f"{b}: geom {g} listed by two objects"
            owner_geom[g] = o["id"]
            gid = geoms.index(g)
            assert model.body(model.geom_bodyid[gid]).name == o["id"], (b, g)
        for t in o["textures"]:
            assert t in textures, (b, o["id"], t)
            assert t not in owner_tex, f"{b}: texture {t} listed by two objects"
            owner_tex[t] = o["id"]
    for g in geoms:
        prefix = g.split(".")[0]
        if g != "floor" and prefix not in room_ids:
            assert owner_geom.get(g) == prefix, f"{b}: geom {g} not recorded under object {prefix}"
    for t in textures:
        if t.split(".")[0] not in room_ids:
            assert t in owner_tex, f"{b}: texture {t} belongs to no object in house.json"
    # textures unique per object: each texture is drawn only through geoms of its owner
    users = collections.defaultdict(set)
    for gid, g in enumerate(geoms):
        mat = model.geom_matid[gid]
        if mat < 0:
            continue
        tex = model.mat_texid[mat][mujoco.mjtTextureRole.mjTEXROLE_RGB]
        if tex >= 0:
            users[textures[tex]].add(owner_geom.get(g, g.split(".")[0]))
    for t, who in users.items():
        assert len(who) == 1, f"{b}: texture {t} is used by {who}"
    for o in meta["objects"]:
        assert len(o["textures"]) >= 1 and all(users[t] == {o["id"]} for t in o["textures"]), (b, o["id"])


def check_uvs(b) -> None:
    model = b.model
    for m in range(model.nmesh):
        adr, n = model.mesh_texcoordadr[m], model.mesh_texcoordnum[m]
        assert n > 0, f"{b}: mesh {model.mesh(m).name} has no UVs"
        uv = model.mesh_texcoord[adr:adr + n]
        assert np.ptp(uv[:, 0]) > 1e-3 and np.ptp(uv[:, 1]) > 1e-3, (b, model.mesh(m).name)
        fadr, fn = model.mesh_faceadr[m], model.mesh_facenum[m]
        ft = model.mesh_facetexcoord[fadr:fadr + fn] + adr
        tri = model.mesh_texcoord[ft]
        e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
        area = np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
        assert np.mean(area > 1e-9) > 0.95, f"{b}: mesh {model.mesh(m).name} has degenerate UVs"


def world_mesh_boxes(b) -> dict:
    """Object id -> (2, 3) world AABB of its visual mesh vertices in the compiled model."""
    model, data = b.model, b.data
    out = {}
    for o in b.meta["objects"]:
        pts = []
        for g in o["geoms"]:
            gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, g)
            if model.geom_type[gid] != mujoco.mjtGeom.mjGEOM_MESH:
                continue
            m = model.geom_dataid[gid]
            v = model.mesh_vert[model.mesh_vertadr[m]:model.mesh_vertadr[m] + model.mesh_vertnum[m]]
            pts.append(v @ data.geom_xmat[gid].reshape(3, 3).T + data.geom_xpos[gid])
        p = np.concatenate(pts)
        out[o["id"]] = np.stack([p.min(0), p.max(0)])
    return out


def check_boxes_and_overlap(b) -> None:
    """house.json bboxes match the compiled meshes; no two objects interpenetrate."""
    boxes = world_mesh_boxes(b)
    objs = {o["id"]: o for o in b.meta["objects"]}
    for oid, box in boxes.items():
        np.testing.assert_allclose(box, np.array(objs[oid]["bbox"]), atol=2e-3, err_msg=f"{b} {oid}")
    for a, c in itertools.combinations(objs, 2):
        if objs[a]["on"] == c or objs[c]["on"] == a:
            continue
        ba, bc = boxes[a], boxes[c]
        inter = np.minimum(ba[1], bc[1]) - np.maximum(ba[0], bc[0])
        assert not np.all(inter > 2e-3), f"{b}: {a} and {c} overlap by {inter}"


def check_support_and_rules(b) -> None:
    objs = {o["id"]: o for o in b.meta["objects"]}
    rooms = {r["id"]: r for r in b.meta["rooms"]}
    allowed = collections.defaultdict(set)
    for rt, items in ROOM_CONTENTS.items():
        for cat, _, _ in items:
            allowed[cat].add(rt)
    for o in objs.values():
        assert rooms[o["room"]]["type"] in allowed[o["category"]], f"{b}: {o['id']} in {o['room']}"
        (x0, y0, z0), (x1, y1, z1) = o["bbox"]
        (rx0, ry0), _, (rx1, ry1), _ = rooms[o["room"]]["polygon"]
        assert rx0 <= x0 and x1 <= rx1 and ry0 <= y0 and y1 <= ry1, f"{b}: {o['id']} leaves its room"
        if o["on"] == "floor":
            assert abs(z0) < 2e-3, (b, o["id"], z0)
        elif o["on"] != "wall":
            s = objs[o["on"]]
            assert s["room"] == o["room"]
            (sx0, sy0, _), (sx1, sy1, sz1) = s["bbox"]
            assert sx0 - 1e-3 <= x0 and x1 <= sx1 + 1e-3 and sy0 - 1e-3 <= y0 and y1 <= sy1 + 1e-3, \
                f"{b}: {o['id']} overhangs its support {s['id']}"
            assert abs(z0 - sz1) <= 2e-3, f"{b}: {o['id']} does not rest on top of {s['id']} ({z0} vs {sz1})"
        for n in o["next_to"]:
            assert n in objs and objs[n]["room"] == o["room"], (b, o["id"], n)
            assert n != o["on"] and objs[n]["on"] != o["id"], f"{b}: {o['id']} / {n}: 'on' pair in next_to"
            ob, nb = np.array(o["bbox"]), np.array(objs[n]["bbox"])
            gap = np.linalg.norm(np.maximum(0.0, np.maximum(ob[0] - nb[1], nb[0] - ob[1])))
            assert gap <= 0.3 + 1e-3, f"{b}: {o['id']} is {gap:.2f} m from its neighbour {n}"


def check_sizes(b) -> None:
    """Objects are sized like the real thing: the drawn size is within the category range."""
    for o in b.meta["objects"]:
        cat = CATEGORIES[o["category"]]
        (x0, y0, z0), (x1, y1, z1) = o["bbox"]
        foot = sorted([x1 - x0, y1 - y0])
        want = sorted([cat.size[0][1], cat.size[1][1]])
        assert foot[1] <= want[1] * 1.25 + 0.06 and foot[0] <= want[0] * 1.25 + 0.06, (b, o["id"], foot)
        assert z1 - z0 <= cat.size[2][1] * 1.25 + 0.3 and z1 - z0 >= cat.size[2][0] * 0.6, (b, o["id"])


def check_connected(b) -> None:
    ok, msg = connected(b.model, b.meta, radius=0.25)
    assert ok, f"{b}: {msg}"


def room_views(b, size=160, directions=6):
    """Room id -> (set of object ids seen in a 360° sweep, rgb/seg from the room camera)."""
    model, data = b.model, b.data
    geom_owner = {}
    for o in b.meta["objects"]:
        for g in o["geoms"]:
            geom_owner[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, g)] = o["id"]
    out = {}
    with Renderer(model, size, size) as r:
        for cam in b.meta["cameras"]:
            cid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, cam["name"])
            quat0 = model.cam_quat[cid].copy()
            seen = set()
            for k in range(directions):
                yaw = np.deg2rad(cam["yaw_deg"] + 360.0 * k / directions)
                model.cam_quat[cid] = _cam_quat(yaw)
                mujoco.mj_forward(model, data)
                seg = r.render(data, cid, "segmentation")
                seen |= {geom_owner[g] for g in np.unique(seg) if g in geom_owner}
            model.cam_quat[cid] = quat0
            mujoco.mj_forward(model, data)
            out[cam["room"]] = seen
    return out


def _cam_quat(yaw: float) -> np.ndarray:
    x = np.array([np.sin(yaw), -np.cos(yaw), 0.0])
    y = np.array([0.0, 0.0, 1.0])
    z = np.cross(x, y)
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.stack([x, y, z], 1).ravel())
    return q


def check_room_views(b) -> None:
    """From inside each room (1 m up, 360° sweep) the room's floor objects are visible."""
    views = room_views(b)
    by_room = collections.defaultdict(list)
    for o in b.meta["objects"]:
        by_room[o["room"]].append(o)
    assert set(views) == {r["id"] for r in b.meta["rooms"]}
    for rid, objs in by_room.items():
        big = [o["id"] for o in objs if o["on"] == "floor" and o["category"] != "rug"]
        seen = views[rid]
        assert seen & {o["id"] for o in objs}, f"{b}: nothing of room {rid} is visible from inside it"
        if big:
            frac = len(seen & set(big)) / len(big)
            assert frac >= 0.6, f"{b}: room {rid} shows only {sorted(seen & set(big))} of {big}"


def check_colors(b, size=128) -> tuple[int, int, list]:
    """The palette colour of each clearly visible object is the colour seen in the render.

    Returns (matching, judged, mismatches) where judged counts (object, room camera) pairs
    with >= 150 pixels of the object's main part and mismatches lists (id, colour, mean rgb).
    """
    model, data = b.model, b.data
    main = {}
    for o in b.meta["objects"]:
        main[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, o["id"] + ".main")] = o
    judged = matched = 0
    bad = []
    with Renderer(model, size, size) as r:
        for cam in b.meta["cameras"]:
            rgb = r.render(data, cam["name"]).astype(float)
            seg = r.render(data, cam["name"], "segmentation")
            for gid, o in main.items():
                mask = seg == gid
                if mask.sum() < 150:
                    continue
                judged += 1
                mean = rgb[mask].mean(0)
                if hue_matches(o["color"], mean):
                    matched += 1
                else:
                    bad.append((o["id"], o["color"], np.round(mean).tolist()))
    return matched, judged, bad
