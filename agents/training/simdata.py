"""Training data from the simulator: houses by seed split, pre-training views, oracle episodes.

Seed splits (houses come from the house store, :func:`mjembodied.houses.path`, which
generates and caches them per seed and generator version):
``train`` = seeds 1000, 1001, ... and ``val`` (model selection) = 900..999, both inside
``mjembodied.houses.TRAIN_SEEDS``; ``test`` (the benchmark) = 10000, 10001, ... inside
``EVAL_SEEDS`` — the range of the shipped ``eval_*`` houses. No test house is ever seen in
training or validation.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import mujoco
import numpy as np
import torch
from tqdm import tqdm

from mjembodied.env.controller import STOP

# Disjoint seed ranges (first seed, count available).
SEED_RANGES = {"train": (1000, 9000), "val": (900, 100), "test": (10000, 100000)}
VIEW_SIZE = 224
VIEW_FOVY = 60.0  # the houses' free-camera fovy, the robot camera's
TARGET_SIZE = 56
STRUCTURE = ("floor", "wall", "ceiling", "other")


def split_seeds(split: str, n: int) -> list[int]:
    if split not in SEED_RANGES:
        raise ValueError(f"unknown split {split!r}; choose from {sorted(SEED_RANGES)}")
    first, count = SEED_RANGES[split]
    if n > count:
        raise ValueError(f"split {split!r} has only {count} seeds, asked for {n}")
    return list(range(first, first + n))


def house_folders(seeds) -> list[Path]:
    """Folders of the houses for ``seeds`` in the house store (``mjembodied.houses.path``:
    cached per seed and generator version, generated on first use)."""
    from mjembodied import houses
    return [houses.path(int(seed)) for seed in tqdm(list(seeds), desc="houses", unit="house", leave=False)]


def seg_classes() -> list[str]:
    """Pre-training segmentation classes: object categories, then structure classes."""
    from mjembodied.houses.categories import CATEGORIES
    return sorted(str(c).replace("_", " ") for c in CATEGORIES) + list(STRUCTURE)


def color_names() -> list[str]:
    from mjembodied.houses.palette import NAMES
    return list(NAMES)


def geom_colors(model: mujoco.MjModel, meta: dict) -> np.ndarray:
    """int64 ``(ngeom + 1,)``: palette colour id of each object's main (coloured) geom, −1 for
    every other geom and the background."""
    index = {c: i for i, c in enumerate(color_names())}
    out = np.full(model.ngeom + 1, -1, dtype=np.int64)
    for obj in meta["objects"]:
        g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"{obj['id']}.main")
        if g >= 0 and obj.get("color") in index:
            out[g] = index[obj["color"]]
    return out


def geom_classes(model: mujoco.MjModel, meta: dict, classes: list[str]) -> np.ndarray:
    """int64 ``(ngeom + 1,)``: class id of each geom (last entry: background → −1)."""
    index = {c: i for i, c in enumerate(classes)}
    by_name = {}
    for obj in meta["objects"]:
        for g in obj["geoms"]:
            by_name[g] = index[str(obj["category"]).replace("_", " ")]
    out = np.full(model.ngeom + 1, -1, dtype=np.int64)
    for g in range(model.ngeom):
        name = model.geom(g).name
        if name in by_name:
            out[g] = by_name[name]
        elif name.endswith(".floor") or name == "floor":
            out[g] = index["floor"]
        elif ".wall" in name:
            out[g] = index["wall"]
        elif name.endswith(".ceiling"):
            out[g] = index["ceiling"]
        else:
            out[g] = index["other"]
    return out


def _free_points(meta: dict, rng: np.random.Generator, n: int, margin: float = 0.35) -> np.ndarray:
    """``n`` (x, y) points inside rooms, ``margin`` from walls, outside object footprints."""
    boxes = [np.asarray(o["bbox"], float) for o in meta["objects"] if o["category"] != "rug"]
    pts, tries = [], 0
    while len(pts) < n and tries < 200 * n:
        tries += 1
        room = meta["rooms"][int(rng.integers(len(meta["rooms"])))]
        poly = np.asarray(room["polygon"], float)
        lo, hi = poly.min(0) + margin, poly.max(0) - margin
        if np.any(hi <= lo):
            continue
        p = rng.uniform(lo, hi)
        if any(b[0][0] - 0.25 < p[0] < b[1][0] + 0.25 and b[0][1] - 0.25 < p[1] < b[1][1] + 0.25 for b in boxes):
            continue
        pts.append(p)
    return np.asarray(pts).reshape(-1, 2)


def pretrain_views(folders, per_house: int, rng: np.random.Generator) -> dict:
    """Egocentric views (camera 1.0 m up, 60° fovy; 70 % facing an object within 4 m, the
    rest a random heading) at free spots of each
    house: ``rgb`` uint8 (N, 224, 224, 3), ``seg`` int64 (N, 56, 56) class ids, ``color`` int64
    (N, 56, 56) palette colour of object main parts (−1 elsewhere), ``depth`` float32
    (N, 56, 56) metres, and the ``classes`` / ``colors`` name lists."""
    from mjembodied.render import Renderer

    classes = seg_classes()
    rgbs, segs, depths, colors = [], [], [], []
    for folder in tqdm(list(folders), desc="pre-training views", unit="house", leave=False):
        meta = json.loads((Path(folder) / "house.json").read_text())
        model = mujoco.MjModel.from_xml_path(str(Path(folder) / "house.xml"))
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        lut, clut = geom_classes(model, meta, classes), geom_colors(model, meta)
        cam = mujoco.MjvCamera()
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        with Renderer(model, VIEW_SIZE, VIEW_SIZE) as r:
            centres = np.array([np.mean(np.asarray(o["bbox"], float), 0)[:2] for o in meta["objects"]]).reshape(-1, 2)
            for x, y in _free_points(meta, rng, per_house):
                yaw = rng.uniform(-math.pi, math.pi)
                near = np.flatnonzero(np.linalg.norm(centres - (x, y), axis=1) < 4.0)
                if near.size and rng.random() < 0.7:  # most views face an object, as navigation does
                    cx, cy = centres[near[int(rng.integers(near.size))]]
                    yaw = math.atan2(cy - y, cx - x) + rng.uniform(-0.5, 0.5)
                d = 0.05
                cam.lookat[:] = (x + d * math.cos(yaw), y + d * math.sin(yaw), 1.0 + rng.uniform(-0.05, 0.05))
                cam.distance, cam.azimuth, cam.elevation = d, math.degrees(yaw), rng.uniform(-10, 5)
                rgbs.append(r.render(data, cam, mode="rgb"))
                depth = r.render(data, cam, mode="depth")
                seg = r.render(data, cam, mode="segmentation")
                seg = seg[..., 0] if seg.ndim == 3 else seg
                s = VIEW_SIZE // TARGET_SIZE
                gid = np.where(seg >= 0, seg, model.ngeom)[s // 2::s, s // 2::s]
                segs.append(lut[gid])
                colors.append(clut[gid])
                depths.append(depth.reshape(TARGET_SIZE, s, TARGET_SIZE, s).mean((1, 3)).astype(np.float32))
    return {"rgb": np.stack(rgbs), "seg": np.stack(segs), "depth": np.stack(depths),
            "color": np.stack(colors), "classes": classes, "colors": color_names()}


def answer_prior(folders):
    """The EQA answer prior (answer distribution of every question text) over ``folders`` —
    what entropy-balances the questions (``mjembodied.env.questions.AnswerPrior``)."""
    from mjembodied.env.house import HouseInfo
    from mjembodied.env.questions import AnswerPrior
    return AnswerPrior.from_houses([HouseInfo.load(f) for f in folders])


def _env(task: str, folder, seed: int, spawn: int, prior=None, segmentation: bool = False):
    import warnings

    import mjembodied
    load = getattr(mjembodied, "load", None)
    if load is None:
        from mjembodied.env import load
    kwargs = {"answer_prior": prior} if task == "eqa" and prior is not None else {}
    if segmentation:
        kwargs["segmentation"] = True
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return load(task, house=str(folder), seed=seed, spawn_steps=spawn, **kwargs)


def oracle_episodes(task: str, folders, cache, rng: np.random.Generator, spawns=(10, 30, 50),
                    per_house: int = 12, noise: float = 0.0, policy=None, max_steps: int = 100,
                    prior=None, beta: float = 0.0, target_cells: int = 0, log=print) -> list[dict]:
    """Run ``per_house`` episodes of ``task`` (``eqa`` / ``evr``) in each house (spawn
    distances cycling through ``spawns``) with the closed-loop oracle — the shortest plan is
    re-computed from the robot's actual pose whenever the robot left the plan's poses, so
    controller drift never misleads it — and add every frame to ``cache`` (with a
    ``policy``, also the features its encoder computed while acting).

    ``prior``: the :func:`answer_prior` that entropy-balances EQA questions (None: the
    environment's default). ``noise``: the probability that an executed action is a random non-stop action instead of
    the oracle's (recovery data); ``policy``: a navigator whose own actions are executed
    instead (DAgger; with probability ``beta`` a step follows the oracle instead, and an
    episode lasts at most 2 × spawn + 10 actions); the oracle's action is always recorded
    as the label. ``target_cells=G``: also record where the targets are in each frame, from
    the segmentation render (:func:`target_cells`, a G × G grid; 0: not recorded).

    Each episode dict: ``start``/``length`` (feature rows of the frame before each action),
    ``actions`` (executed action ids, last = stop), ``labels`` (oracle action per frame),
    ``question``, ``answer``, ``question_type``, ``category`` (the target's), ``target``,
    ``house``, ``spawn_steps``, ``d_0``/``d_T`` (geodesic m); EVR adds ``target_box`` (the
    target's box in the first view, the task's observation); with ``target_cells``,
    ``target_cells`` (per frame, the ``[cell, coverage]`` pairs of :func:`target_cells`)."""
    episodes, failures = [], 0
    for folder in tqdm(list(folders), desc=f"{task} episodes", unit="house", leave=False):
        try:
            env = _env(task, folder, int(rng.integers(2 ** 31)), spawns[0], prior, segmentation=target_cells > 0)
        except Exception as exc:  # a house the task cannot use (no question, no target)
            failures += 1
            log(f"skipping house {folder}: {type(exc).__name__}: {exc}")
            continue
        try:
            for k in range(per_house):
                spawn = int(spawns[k % len(spawns)])
                limit = max_steps if policy is None else min(max_steps, 2 * spawn + 10)
                ep = _rollout(env, spawn, rng, noise, policy, limit, beta, target_cells)
                if ep is None:
                    failures += 1
                    continue
                frames = ep.pop("frames")
                rows = cache.add(np.stack(frames), given=ep.pop("features", None))
                ep.update(start=rows.start, length=len(rows), house=Path(folder).name)
                episodes.append(ep)
        finally:
            env.close()
    if failures:
        log(f"{task}: {failures} houses/episodes skipped (no usable target)")
    return episodes


class _Collector:
    """The agent of :func:`oracle_episodes` (run by :func:`mjembodied.episode.run_episode`):
    at every frame the oracle's action is the label (:class:`~mjembodied.episode.OracleAgent`:
    re-planned when the robot left the plan's poses); executed is the oracle's (with
    probability ``noise`` a random other move instead, never instead of a stop), or with a
    ``policy`` the policy's own (with probability ``beta`` the oracle's); the step limit
    ``max_steps`` makes the last action a stop. Records per frame the frame, label, executed
    action, the policy's features and (``grid`` > 0) the target cells."""

    def __init__(self, rng, noise: float, policy, max_steps: int, beta: float, grid: int):
        from mjembodied.episode import OracleAgent
        self.oracle, self.rng, self.noise, self.policy = OracleAgent(), rng, noise, policy
        self.max_steps, self.beta, self.grid = max_steps, beta, grid

    def reset(self, env):
        self.plan = self.oracle.reset(env)
        ep = env.task.episode
        self.frames, self.actions, self.labels, self.feats, self.cells = [], [], [], [], []
        self.gids = _target_geoms(env, ep.targets) if self.grid else None
        return self.policy.initial_state(ep.question or "") if self.policy is not None else None

    def act(self, observation, state):
        label, self.plan = self.oracle.label(observation, self.plan)
        rng = self.rng
        if self.policy is not None:
            act, state = self.policy.act(observation["rgb"], state)
            self.feats.append(state["features"])
            if self.beta > 0 and rng.random() < self.beta:
                act = label
        elif label != STOP and self.noise > 0 and rng.random() < self.noise:
            act = int(rng.choice([a for a in range(3) if a != label]))
        else:
            act = label
        if len(self.actions) + 1 >= self.max_steps:
            act = STOP
        self.frames.append(observation["rgb"])
        if self.grid:
            self.cells.append(target_cells(observation["segmentation"], self.gids, self.grid))
        self.actions.append(int(act))
        self.labels.append(label)
        return int(act), state

    def answer(self, observations, state):
        return None


def _rollout(env, spawn: int, rng, noise: float, policy, max_steps: int, beta: float = 0.0, grid: int = 0):
    """One episode of :class:`_Collector`; None when the house has no target ``spawn``
    actions away or no plan to it."""
    from mjembodied.episode import run_episode
    from mjembodied.nav.planner import PlanningError
    from mjembodied.nav.world import SpawnError

    agent = _Collector(rng, noise, policy, max_steps, beta, grid)
    try:
        rec = run_episode(env, agent, spawn_steps=spawn).record
    except (SpawnError, PlanningError):  # no target this far away in this house / no plan
        return None
    task = env.task
    ep = task.episode
    actions = agent.actions
    actions[-1] = STOP
    target = ep.targets[0]
    out = {"frames": agent.frames, "actions": actions, "labels": agent.labels,
           "question": ep.question or "", "answer": ep.answer,
           "question_type": ep.question_type or task.name, "category": target.category,
           "target": target.id, "spawn_steps": spawn, "d_0": rec["d_0"], "d_T": rec["d_T"]}
    if grid:
        out["target_cells"] = agent.cells
    if agent.feats:  # the policy's encoder features of its frames, cached as they are
        out["features"] = torch.cat(agent.feats).half()
    if "target_box" in ep.info:  # EVR: the target's box in the first view
        out["target_box"] = [float(v) for v in ep.info["target_box"]]
    return out


def _target_geoms(env, targets) -> np.ndarray:
    model = env.physics.model.ptr
    ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, g) for obj in targets for g in obj.geoms]
    return np.asarray([g for g in ids if g >= 0], dtype=np.int64)


def target_cells(seg: np.ndarray, geoms: np.ndarray, grid: int) -> list:
    """Where the target geoms ``geoms`` are in a segmentation frame ``seg`` (geom ids, H × W):
    ``[[cell, coverage], ...]`` over a ``grid`` × ``grid`` partition of the frame (cell =
    row · grid + column, coverage = round(255 · the share of the cell's pixels), only
    cells with coverage > 0) — the encoder's last map is such a grid."""
    mask = torch.from_numpy(np.isin(np.asarray(seg), geoms).astype(np.float32))[None, None]
    share = torch.nn.functional.adaptive_avg_pool2d(mask, grid).flatten()
    cover = torch.round(share * 255).to(torch.int64)
    return [[int(c), int(cover[c])] for c in torch.nonzero(cover).flatten().tolist()]


def target_views(task: str, folders, cache, rng: np.random.Generator, per_house: int = 10,
                 prior=None, log=print) -> list[dict]:
    """Extra answering examples at a fraction of the cost of episodes: for ``per_house``
    questions (``eqa``, entropy-balanced under ``prior``) or objects (``evr``) of each house,
    5 egocentric frames like the end of an oracle episode — two forward steps towards a free
    spot 0.5–1.5 m from the target with line of sight to it, still turned by up to ±30°, then
    facing it — rendered by MuJoCo with a camera like the robot's (1.0 m, fovy 60).
    Episode dicts as :func:`oracle_episodes` (``actions`` all stop, no navigation), with
    ``target_box``: the target's box in the last view (:func:`~mjembodied.env.tasks.evr.view_box`),
    which stands in for EVR's first view."""
    from mjembodied.env.house import HouseInfo
    from mjembodied.env.tasks.evr import view_box
    from mjembodied.env.questions import Vocabulary, balanced_questions
    from mjembodied.render import Renderer

    out = []
    for folder in tqdm(list(folders), desc=f"{task} target views", unit="house", leave=False):
        house = HouseInfo.load(folder)
        meta = json.loads((Path(folder) / "house.json").read_text())
        model = mujoco.MjModel.from_xml_path(str(Path(folder) / "house.xml"))
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        if task == "eqa":
            items = balanced_questions(house, prior, Vocabulary([house]))
            items = [(q, house.object(q.target)) for q in items]
        else:
            items = [(None, o) for o in house.objects]
        order = rng.permutation(len(items))[:per_house]
        cam = mujoco.MjvCamera()
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        with Renderer(model, VIEW_SIZE, VIEW_SIZE) as r:
            for i in order:
                q, obj = items[int(i)]
                views = _approach(model, data, meta, obj, rng)
                if views is None:
                    continue
                frames = []
                for x, y, yaw in views:
                    cam.lookat[:] = (x + 0.05 * math.cos(yaw), y + 0.05 * math.sin(yaw), 1.0)
                    cam.distance, cam.azimuth, cam.elevation = 0.05, math.degrees(yaw), 0.0
                    frames.append(r.render(data, cam, mode="rgb"))
                rows = cache.add(np.stack(frames))
                out.append({"start": rows.start, "length": len(rows), "actions": [3] * len(rows),
                            "labels": [3] * len(rows), "question": q.text if q else "",
                            "answer": q.answer if q else obj.category,
                            "question_type": q.type if q else task, "category": obj.category,
                            "target": obj.id, "house": Path(folder).name, "spawn_steps": 0,
                            "d_0": 0.0, "d_T": 0.0, "source": "target_views",
                            "poses": [list(v) for v in views],
                            "target_box": view_box(views[-1], obj.bbox_min, obj.bbox_max, (VIEW_SIZE, VIEW_SIZE),
                                                   1.0, VIEW_FOVY, camera_forward=0.0).tolist()})
    return out


def _approach(model, data, meta, obj, rng, tries: int = 40):
    """Five (x, y, yaw) poses ending in a view of ``obj`` (see :func:`target_views`)."""
    lo, hi = np.asarray(obj.bbox_min, float), np.asarray(obj.bbox_max, float)
    centre = (lo + hi) / 2
    half = (hi - lo)[:2] / 2
    boxes = [np.asarray(o["bbox"], float) for o in meta["objects"] if o["category"] != "rug"]
    rooms = [np.asarray(r["polygon"], float) for r in meta["rooms"]]
    gids = {mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, g) for g in obj.geoms}
    geomid = np.zeros(1, np.int32)
    group = np.array([1, 0, 0, 0, 0, 0], np.uint8)

    def free(p):
        inside = any(np.all(p >= poly.min(0) + 0.3) and np.all(p <= poly.max(0) - 0.3) for poly in rooms)
        return inside and not any(b[0][0] - 0.3 < p[0] < b[1][0] + 0.3 and b[0][1] - 0.3 < p[1] < b[1][1] + 0.3
                                  for b in boxes)

    for _ in range(tries):
        th = rng.uniform(-math.pi, math.pi)
        d = np.array([math.cos(th), math.sin(th)])
        reach = float(np.abs(d) @ half)  # distance from the centre to the bbox edge along d
        p = centre[:2] + d * (reach + rng.uniform(0.5, 1.5))
        if not free(p):
            continue
        eye = np.array([p[0], p[1], 1.0])
        aim = np.array([centre[0], centre[1], float(np.clip(centre[2], 0.1, 1.8))])
        mujoco.mj_ray(model, data, eye, aim - eye, group, 1, -1, geomid)
        if int(geomid[0]) not in gids:
            continue
        face = math.atan2(centre[1] - p[1], centre[0] - p[0])
        turn = rng.uniform(-math.pi / 6, math.pi / 6)
        poses = []
        for k in range(5):
            back = max(0, 2 - k) * 0.25
            q = p + d * back if free(p + d * back) else p
            yaw = face + (turn if k < 4 else rng.uniform(-0.14, 0.14))
            poses.append((float(q[0]), float(q[1]), yaw))
        return poses
    return None
