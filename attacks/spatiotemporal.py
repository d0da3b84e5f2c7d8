"""The spatiotemporal attack (Liu et al., "Spatiotemporal Attacks for Embodied Agents", ECCV
2020, Sec. 4) and its two ablations, ``random-views`` and ``target-only``.

Threat model: white box through the differentiable proxy renderer; the attacker changes the
textures of house objects (texel L∞ ≤ ε in the stored uint8 values, ε = 32/255 by default —
under MuJoCo's modulate shading this bounds the change of every textured pixel by ε too),
and the result is written back into MuJoCo (the black box). Targets: ``qa`` (lower P(correct
answer) of the QA model over the frames it reads), ``evr`` (lower P(correct category)),
``nav`` (push the navigator to Stop along the trajectory, which raises d_T; see
:mod:`mjembodied.attacks.objective`).

Method:

1. **Trajectory attention** (:mod:`~mjembodied.attacks.attention`): Grad-CAM weights of the
   views the victim read (on the recorded MuJoCo frames), normalised
   ``w̄ = (w − μ)/(σ² + ε)``; the top K (3) views are attacked.
2. **Contextual objects** (:mod:`~mjembodied.attacks.context`): every house object in those
   views (segmentation), ranked by attention-weighted pixel share; the first M (all). With
   ``structure=True`` (the default) the rooms' floor, wall and ceiling surfaces count as
   objects too — in the paper's SUNCG houses the room shells are objects of the house as
   well; here they decide colour questions: a blue bathtub at 32/255 stays P(blue) = 1.0
   with objects alone and goes to 0.0 with its room's walls (eval_10003, seed 1).
3. **Update** ``Δφ_m = Σ_k 1(x_m ∈ Φ(S_k)) · ω_k · ∇_{φ_m} L`` — each object's texture
   gradient is scaled by the summed weight ω of the selected views it appears in (ω is the
   affine image of w̄ that keeps every selected view's sign positive, see
   :meth:`TrajectoryAttention.update_weights`).
4. **Loss** ``L = E_c[L_adv(y | S, R(X, c)) + λ ‖R(X, c) − R(X_adv, c)‖]`` with λ = 1; ‖·‖
   is the root-mean-square colour change of a view (the L2 norm over √(3HW); the raw L2 norm
   of a 224² image would outweigh a probability a hundredfold). The paper's ``L_adv`` is
   P(y) (``loss="prob"``); the default is the margin ``z_y − max_{j≠y} z_j`` of the logits
   (``loss="margin"``; "log" is log P): a confident answer has P(y) = 1.0 in float32, its
   gradient vanishes, and the perceptual term then holds the textures at the clean ones —
   measured on a red wardrobe at 32/255, P stays 1.0 with P(y) and falls to 0.0 with the
   margin. Flipping the answer is the same event for all three (margin < 0 ⇔ y is not the
   argmax). The frames the victim reads but that were not selected are rendered with the
   current textures too (no gradient).
5. **EOT** (:mod:`~mjembodied.attacks.eot`): per attacked object, ``eot_views`` (5) views
   one metre from it at azimuths uniform over [0°, 180°] (free space only), each standing in
   for the selected view that shows the object best; plus ``jitter`` re-takes of the selected
   views from poses a few cm / degrees away. Each iteration draws ``eot_batch`` of these
   samples (EOT's stochastic estimate of the expectation) besides the recorded views.
6. **Optimiser**: SGD, momentum 0.9, weight decay 1e-4 on the perturbation δ, 60
   iterations; each iteration the gradient is divided by its root mean square over the
   texels that receive any, so that the learning rate ``lr`` is in units of the budget (a
   typical texel steps ``lr · ε`` before momentum; the loss's own gradient shrinks by
   orders of magnitude as it saturates). Every iterate is projected into the budget and
   snapped to the uint8 grid (straight-through), so the proxy optimises what is written
   back.
7. ``transfer_eot=True`` (beyond the paper, :mod:`~mjembodied.attacks.transfer`): JPEG at
   ``jpeg_quality`` on the textures (exact forward, differentiable-JPEG gradient) in half
   the iterations, and on most views lighting / tint jitter, uint8 noise and either the
   measured gap of MuJoCo with shadows and 4× MSAA against the proxy on that clean view or
   a synthetic shadow field and MSAA-like edge mixing.
8. Optional realism terms, off by default: ``tv`` (total variation of δ) and ``palette``
   (distance to the house's ``house.json`` palette, else the generator's), both weights on
   the loss.
9. ``feature`` (beyond the paper, default 0): a question-agnostic term, ``feature`` times the
   mean cosine similarity of the victim encoder's features of every view the loss shades
   (after the transfer augmentation) to those of the same view's clean render. Lowering it
   changes what the views *show* rather than one answer, so that other questions about the
   same scene flip too (the paper's generalisation Q); it reads nothing of those questions.

All views and EOT samples of an iteration go through one ``proxy.shade`` on cached
G-buffers and one victim encoder pass (views shared by samples are encoded once).

Several episodes at once (``attack(scene, also=[scene_b, ...])``, same house and target):
steps 1, 2 and 5 run per episode, the perturbed textures are the union of their contextual
objects' (each texture's ω-scale the largest any episode gives it), and the loss is the mean
of the episodes' losses, each with its own views and EOT draw — one perturbation against
other questions, start points or the agent's own rollouts (:mod:`~mjembodied.attacks.rounds`).
``kappa`` (default None) floors the margin at −kappa (C&W's confidence), so that an episode
already flipped by that much stops pulling the update away from the others.

Defaults: eps 32/255, steps 60, K 3, M all (room surfaces included), margin loss, λ 1,
lr 0.1, momentum 0.9, weight decay 1e-4, 5 EOT views per object, 2 jitter copies, 8 EOT
samples per iteration, no transfer_eot. ``loss="prob", structure=False`` is the paper's
method to the letter.

Example::

    from mjembodied import attacks
    scene = attacks.AttackScene.from_episode(env, record, victim="qa")
    result = attacks.get("spatiotemporal", eps=32 / 255, seed=0)(scene)
    result.evaluation["attacked"]["proxy"]        # {'prediction': ..., 'correct': False}
    result.save("out/attack")

Ablations: ``random-views`` picks the K views uniformly at random (equal weights);
``target-only`` attacks only the question's target object (in the selected views).
"""

from __future__ import annotations

import time
import weakref

import numpy as np
import torch
from scipy import ndimage

from .attention import random_views, trajectory_attention
from .base import Attack, Perturbation
from .context import contextual_objects
from .eot import EOTView, facing_from, jitter_views, object_views
from .objective import VictimObjective, stack_samples
from .realism import palette_distance, total_variation
from .transfer import TransferEOT, edge_mask

# G-buffers of EOT views per scene (a scene's model and recorded poses never change), so
# that attacks run again on one scene (ablations, budget sweeps, checks) rasterize once
_VIEW_CACHE: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()

DEFAULTS = {
    "k": 3, "m": None, "layer": None, "lam": 1.0, "lr": 0.1, "momentum": 0.9,
    "weight_decay": 1e-4, "loss": "margin", "eot_views": 5, "eot_distance": 1.0,
    "eot_min_share": 0.002, "jitter": 2, "jitter_xy": 0.05, "jitter_yaw": 4.0,
    "eot_batch": 8, "transfer_eot": False, "jpeg_quality": 75, "tv": 0.0, "palette": 0.0,
    "batch_views": True, "normalise": "rms", "rest_refresh": None, "structure": True,
    "kappa": None, "feature": 0.0, "horizon": 1.0,
}


class SpatiotemporalAttack(Attack):
    """The paper's spatiotemporal texture attack (see the module docstring).

    Parameters (besides ``eps``, ``steps``, ``seed``): ``k`` views; ``m`` contextual objects
    (None: all); ``layer`` Grad-CAM layer (None: the encoder's last); ``lam`` λ; ``lr``,
    ``momentum``, ``weight_decay`` (SGD); ``loss`` "prob" (the paper's P(y)), "log"
    (log P(y)) or "margin" (correct logit minus the best other; the default, see the
    module docstring); ``eot_views`` per object, ``eot_distance`` (m), ``eot_min_share`` (pixel
    share an EOT view must show of its object), ``jitter`` copies, ``jitter_xy`` (m σ),
    ``jitter_yaw`` (° σ), ``eot_batch`` samples per iteration; ``transfer_eot``,
    ``jpeg_quality`` (None: PNG); ``tv``, ``palette`` weights; ``batch_views`` (False:
    render and encode view by view — same result, for the speed benchmark);
    ``normalise`` "rms" / "max" (the gradient scale divided out each step); ``rest_refresh``
    how often (iterations) the read-but-unselected views showing attacked textures are
    re-rendered (None: every iteration when there are at most 4, else every 4th — the
    navigator reads every step of the trajectory); ``structure`` (default True) also
    perturbs the floor, wall and ceiling textures seen in the selected views; ``kappa``
    floors the margin loss at −kappa (None: no floor); ``feature`` weighs the encoder-feature
    similarity to the clean views (0: off; see the module docstring); ``horizon`` (nav
    target) the share of the trajectory, from its start, where the stop is pushed for (1:
    all of it; :class:`~.objective.VictimObjective`).
    ``attack(scene, also=[...])`` optimises against further episodes of the house too (see
    the module docstring).
    """

    name = "spatiotemporal"
    targets = ("qa", "nav", "evr")
    perturbs = ("texture",)
    defaults = dict(DEFAULTS)
    multi_scene = True
    view_selection = "attention"     # "attention" | "random"
    object_selection = "context"     # "context" | "target"

    def __init__(self, eps: float = 32 / 255, steps: int = 60, seed: int = 0, **params):
        super().__init__(eps=eps, steps=steps, seed=seed, **params)
        p = self.params
        if int(p["k"]) < 1:
            raise ValueError(f"k (views) must be >= 1, got {p['k']}")
        if p["m"] is not None and int(p["m"]) < 1:
            raise ValueError(f"m (contextual objects) must be >= 1 or None, got {p['m']}")
        if p["loss"] not in ("prob", "log", "margin"):
            raise ValueError(f"loss must be 'prob' (the paper's P(y)), 'log' or 'margin', got "
                             f"{p['loss']!r}")
        for key in ("eot_views", "jitter", "eot_batch"):
            if int(p[key]) < 0:
                raise ValueError(f"{key} must be >= 0, got {p[key]}")
        if p["normalise"] not in ("rms", "max"):
            raise ValueError(f"normalise must be 'rms' or 'max', got {p['normalise']!r}")
        if float(p["lr"]) <= 0:
            raise ValueError(f"lr must be > 0, got {p['lr']}")
        if float(p["feature"]) < 0:
            raise ValueError(f"feature (the feature-similarity weight) must be >= 0, got {p['feature']}")

    # ----------------------------------------------------------------------------------
    def forward(self, scene, gen: torch.Generator, also=()) -> Perturbation:
        p = self.params
        parts = []   # per episode: (scene, objective, attention, ω, contextual objects)
        for sc in (scene, *also):
            objective = VictimObjective(sc.victim, sc.target, sc.record, sc.steps_used,
                                        label=None if sc.target == "nav" else sc.label,
                                        horizon=p["horizon"])
            steps = list(objective.steps)
            layer = p["layer"] or objective.default_layer()
            with self.stage("attention"):
                if self.view_selection == "random":
                    att = random_views(steps, int(p["k"]), gen)
                else:
                    att = trajectory_attention(objective.attention_pass, sc.frames[steps],
                                               steps, layer, int(p["k"]))
                omega = att.update_weights()
            with self.stage("context"):
                objects = self._objects(sc, att, omega)
            parts.append((sc, objective, att, omega, objects))
        _sc, _objective, att, _omega, objects = parts[0]
        every = list({o.id: o for part in parts for o in part[4]}.values())
        self.note(frame_weights=att.frame_weights(), objects=[o.id for o in every],
                  attention=att.to_json(), context=[o.to_json() for o in objects])
        if also:
            self.note(also=[{"question": sc.question, "seed": sc.record.get("seed"),
                             "steps": len(sc.trajectory), "objects": [o.id for o in objs]}
                            for sc, _o, _a, _w, objs in parts[1:]])
        if not every:
            self.note(empty="no house object with a texture is visible in the selected views")
            return Perturbation()
        names = list(dict.fromkeys(t for o in every for t in o.textures))
        scale = {}
        for _sc, _objective, _att, omega, objs in parts:
            for o in objs:
                s_m = sum(omega.get(s, 0.0) for s in o.shares)
                for t in o.textures:
                    scale[t] = max(scale.get(t, 0.0), s_m)
        pools = []
        with self.stage("eot"):
            for sc, objective, att, _omega, objs in parts:
                pool, eot_views = self._eot_pool(sc, objective, att, objs, gen)
                pools.append((sc, objective, att, pool))
                if sc is scene:
                    self.note(eot=[v.to_json() for v in eot_views])
        self.note(texture_scale=scale)
        with self.stage("optimise"):
            textures = self._optimise(pools, names, scale, gen)
        return Perturbation(textures=textures)

    # -- selection ---------------------------------------------------------------------
    def _objects(self, scene, att, omega):
        tops = list(att.top_steps)   # MuJoCo segmentation of the K views only (not all steps)
        segs = dict(zip(tops, scene.render_mujoco(tops, mode="segmentation")))
        only = None
        if self.object_selection == "target":
            only = list(scene.record.get("targets") or [])
            if not only:
                raise ValueError("target-only needs the record's 'targets' (the question's "
                                 "target object)")
        m = self.params["m"]
        records = dict(scene.objects)
        if self.params["structure"] and only is None:
            records.update(structure_records(scene))
        objs = contextual_objects(segs, omega, records, scene.model,
                                  m=None if m is None else int(m), only=only)
        if not objs and only is not None:
            # the target is in none of the selected views: use every view it is seen in
            steps = list(att.steps)
            segs = {s: scene.segmentation[s] for s in steps}
            objs = contextual_objects(segs, {s: 1.0 for s in steps}, scene.objects, scene.model,
                                      only=only)
            for s in steps:
                omega.setdefault(s, 1.0 if any(s in o.shares for o in objs) else 0.0)
        return objs

    # -- EOT pool ------------------------------------------------------------------------
    def _eot_pool(self, scene, objective, att, objects, gen):
        """Samples [{"replace": [(position in steps, GBuffer, base pose)], "views":
        [EOTView]}]."""
        from .scene import EGO_OFFSET, camera_pose as step_camera
        p = self.params
        steps = list(objective.steps)
        fovy = scene.camera_at(steps[0]).fovy
        pos_of = {s: i for i, s in enumerate(steps)}
        replaceable = set(objective.replaceable)
        if not replaceable:   # a one-frame EVR episode: its only view holds the target box
            return [], []
        tops = [s for s in att.top_steps if pos_of[s] in replaceable]      # EVR: not frame 0
        selected = tops or [steps[max(replaceable)]]
        occupancy = None
        if scene.env is not None and getattr(scene.env.task, "nav", None) is not None:
            occupancy = scene.env.task.nav.occupancy
        pool, views = [], []
        cache = _VIEW_CACHE.setdefault(scene, {})

        def gbuffer(pose):
            key = tuple(round(float(v), 9) for v in pose)
            if key not in cache:
                cache[key] = scene.gbuffers_at([step_camera({"pose": pose}, fovy=fovy)])
            return cache[key]

        if occupancy is not None and int(p["eot_views"]) > 0:
            walls = occupancy.union(occupancy.colliding,
                                    at_height=float(scene.camera_at(steps[0]).pos[2]))
            for obj in objects:
                if obj.id not in scene.objects:   # room surfaces: no object to walk around
                    continue
                record = scene.objects[obj.id]
                geoms = torch.as_tensor(scene.object_geoms(obj.id), dtype=torch.long)
                step = max(selected, key=lambda s: (obj.shares.get(s, 0.0), s))
                cam = scene.camera_at(step)

                def visible(pose, geoms=geoms):
                    gb = gbuffer(pose)
                    share = float(torch.isin(gb.segmentation, geoms).float().mean())
                    return gb if share >= float(p["eot_min_share"]) else None

                own = ndimage.binary_dilation(occupancy.union(geoms.tolist()), iterations=2)
                found = object_views(record, occupancy, facing_from(record, cam.pos[:2]), gen,
                                     step, n=int(p["eot_views"]), distance=float(p["eot_distance"]),
                                     visible=visible, offset=EGO_OFFSET, blocked=walls & ~own)
                for view, gb in found:
                    pool.append({"replace": [(pos_of[step], gb, view.pose)], "views": [view]})
                    views.append(view)
        if occupancy is not None and int(p["jitter"]) > 0 and tops:
            copies = jitter_views([(s, scene.trajectory[s]["pose"]) for s in tops], occupancy, gen,
                                  copies=int(p["jitter"]), xy_sigma=float(p["jitter_xy"]),
                                  yaw_sigma_degrees=float(p["jitter_yaw"]))
            for copy_views in copies:
                pool.append({"replace": [(pos_of[v.step], gbuffer(v.pose), v.pose)
                                         for v in copy_views],
                             "views": copy_views})
                views.extend(copy_views)
        return pool, views

    # -- optimisation --------------------------------------------------------------------
    def _optimise(self, parts, names, scale, gen):
        """SGD on one texture perturbation against every ``(scene, objective, att, pool)``
        of ``parts``; the loss is their mean (each part one episode of the house)."""
        p = self.params
        scene0 = parts[0][0]
        clean = scene0.clean_textures(names)
        delta = {k: torch.zeros_like(v, requires_grad=True) for k, v in clean.items()}
        sgd = _SGD(delta, lr=float(p["lr"]) * self.budget.radius, momentum=float(p["momentum"]),
                   weight_decay=float(p["weight_decay"]))
        transfer = TransferEOT(jpeg_quality=p["jpeg_quality"]) if p["transfer_eot"] else None
        palette = None
        if float(p["palette"]) > 0:  # the house's colours, else the generator's palette
            palette = scene0.house.get("palette")
            if not palette:
                from mjembodied.houses import PALETTE
                palette = PALETTE
        terms = [_Term(self, sc, objective, att, pool, names, transfer)
                 for sc, objective, att, pool in parts]
        profile = {"proxy": 0.0, "victim": 0.0, "backward_victim": 0.0, "backward_proxy": 0.0,
                   "step": 0.0}
        kappa = None if p["kappa"] is None else float(p["kappa"])
        for it in range(self.steps):
            x = {k: self.budget(clean[k] + delta[k], clean[k]) for k in names}
            x_r = transfer.textures(x, gen) if transfer is not None else x
            mark = {}
            loss, probs = 0.0, []
            for term in terms:
                adv, per, prob, imgs = term.forward(x_r, it, gen, kappa, profile)
                loss = loss + (adv + float(p["lam"]) * per) / len(terms)
                probs.append(prob)
                if imgs.requires_grad:
                    imgs.register_hook(lambda g: mark.setdefault("t", time.perf_counter()) and None)
            if float(p["tv"]) > 0:
                loss = loss + float(p["tv"]) * total_variation(x, clean)
            if palette is not None:
                loss = loss + float(p["palette"]) * palette_distance(x, palette)
            for d in delta.values():
                d.grad = None
            t3 = time.perf_counter()
            loss.backward()
            t4 = time.perf_counter()
            th = mark.get("t", t4)
            with torch.no_grad():
                for k in names:
                    if delta[k].grad is not None:
                        delta[k].grad.mul_(scale.get(k, 0.0))
                norm = _grad_norm([delta[k].grad for k in names if delta[k].grad is not None],
                                  p["normalise"])
                if norm > 0:
                    for k in names:
                        if delta[k].grad is not None:
                            delta[k].grad.div_(norm)
                sgd.step()
                for k in names:
                    delta[k].copy_(self.budget.project(clean[k] + delta[k], clean[k]) - clean[k])
            t5 = time.perf_counter()
            profile["backward_victim"] += th - t3
            profile["backward_proxy"] += t4 - th
            profile["step"] += t5 - t4
            self.log(it, float(probs[0][0].detach()))
        batch = int(p["eot_batch"])
        self.note(profile={k: round(v, 4) for k, v in profile.items()},
                  eot_samples_per_iteration=min(batch, len(terms[0].pool)),
                  eot_pool=len(terms[0].pool))
        if len(terms) > 1 and self.steps:   # P(correct) of each episode's recorded views
            self.note(episode_probs=[round(float(q[0].detach()), 6) for q in probs])
        with torch.no_grad():
            return {k: self.budget(clean[k] + delta[k], clean[k]) for k in names}

    def _gaps(self, scene, transfer, steps, top_pos, base_gb, pool, clean_img) -> dict:
        """{id(GBuffer): (1, H, W, 3) gap ratio} of every view the optimisation shades with
        gradient: the black box (MuJoCo with shadows and MSAA) rendered once on the clean
        scene, divided by the proxy's clean render (cached per scene and view)."""
        from .transfer import black_box_renders, gap_ratio
        cache = _VIEW_CACHE.setdefault(scene, {})
        views = [(("step", steps[i]), base_gb[i], scene.data_at(steps[i])) for i in top_pos]
        for entry in pool:
            for _pos, gb, pose in entry["replace"]:
                views.append((("pose",) + tuple(round(float(v), 9) for v in pose), gb, pose))
        settings = (transfer.gap_shadows, transfer.gap_msaa, transfer.gap_shadowsize)
        todo = [(k, gb, d) for k, gb, d in views if ("gap", settings, k) not in cache]
        if todo:
            datas = [d if not isinstance(d, tuple) else _posed_data(scene, d) for _k, _gb, d in todo]
            renders = black_box_renders(scene.model, datas, scene.camera_name, scene.height,
                                        scene.width, *settings)
            for (k, gb, _d), img in zip(todo, renders):
                cache[("gap", settings, k)] = gap_ratio(img[None], self._clean_render(scene, gb, clean_img))
        return {id(gb): cache[("gap", settings, k)] for k, gb, _d in views}

    @staticmethod
    def _shade(scene, gbs, textures, batched: bool) -> torch.Tensor:
        from mjembodied.render.proxy import GBuffer
        if batched:
            return scene.proxy.shade(GBuffer.stack(gbs), textures)
        return torch.cat([scene.proxy.shade(gb, textures) for gb in gbs])

    @staticmethod
    def _encode(objective, imgs, batched: bool) -> torch.Tensor:
        if batched:
            return objective.encode(imgs)
        return torch.cat([objective.encode(imgs[i:i + 1]) for i in range(imgs.shape[0])])

    @staticmethod
    def _clean_render(scene, gb, cache: dict) -> torch.Tensor:
        key = id(gb)
        if key not in cache:
            with torch.no_grad():
                cache[key] = (gb, scene.proxy.shade(gb))
        return cache[key][1]


def structure_records(scene) -> dict:
    """Room surfaces as contextual "objects" (``structure=True``): {"room_0.walls":
    {"category": "walls", "geoms": [...], "textures": [...]}, ...} for the floor, walls and
    ceiling of every room of ``house.json`` whose geom and texture the model has."""
    import mujoco
    out = {}
    for room in scene.house.get("rooms", []):
        for part in ("floor", "walls", "ceiling"):
            name = f"{room['id']}.{part}"
            gid = mujoco.mj_name2id(scene.model, mujoco.mjtObj.mjOBJ_GEOM, name)
            tid = mujoco.mj_name2id(scene.model, mujoco.mjtObj.mjOBJ_TEXTURE, name)
            if gid >= 0 and tid >= 0:
                out[name] = {"category": part, "geoms": [name], "textures": [name]}
    return out


def _posed_data(scene, pose):
    """A private MjData of the scene's model with the robot base at ``pose`` (x, y, yaw) —
    the robot stands where the EOT camera is, as in ``scene.gbuffers_at``."""
    import mujoco
    data = scene.data_at(scene.steps_used[0])
    for joint, value in zip(("robot/base_x", "robot/base_y", "robot/base_yaw"), pose):
        jid = mujoco.mj_name2id(scene.model, mujoco.mjtObj.mjOBJ_JOINT, joint)
        data.qpos[scene.model.jnt_qposadr[jid]] = float(value)
    mujoco.mj_forward(scene.model, data)
    return data


def _draw_samples(pool: list, top_gbs: list, n: int, batch: int, gen: torch.Generator):
    """This iteration's EOT draw: ``batch`` samples of ``pool`` without replacement.

    Returns the G-buffers to shade with gradient — the K selected views ``top_gbs`` first,
    then each drawn sample's replacement views — and ``index`` (1 + drawn, n) int: row 0 the
    recorded views (0..n-1), each further row one sample, its replaced positions pointing
    past ``n`` into the replacement views' features (see :func:`stack_samples`)."""
    chosen = [] if not pool else \
        torch.randperm(len(pool), generator=gen)[:min(batch, len(pool))].tolist()
    gbs = list(top_gbs)
    index = [list(range(n))]
    for c in chosen:
        row = list(range(n))
        for pos, gb, _pose in pool[c]["replace"]:
            row[pos] = n + len(gbs) - len(top_gbs)
            gbs.append(gb)
        index.append(row)
    return gbs, np.asarray(index)


class _SGD:
    """``torch.optim.SGD``'s update (momentum, dampening 0, weight decay, not Nesterov) on a
    dict of leaf tensors: ``g ← ∇ + wd·δ; v ← μ·v + g; δ ← δ − lr·v``. Written out because
    importing ``torch.optim`` loads ``torch._dynamo`` (seconds on these machines)."""

    def __init__(self, params: dict, lr: float, momentum: float, weight_decay: float):
        self.params, self.lr, self.momentum, self.wd = params, lr, momentum, weight_decay
        self.buf: dict = {}

    @torch.no_grad()
    def step(self) -> None:
        for k, x in self.params.items():
            if x.grad is None:
                continue
            g = x.grad + self.wd * x if self.wd else x.grad
            if self.momentum:
                g = self.buf[k] = g.clone() if k not in self.buf else \
                    self.buf[k].mul_(self.momentum).add_(g)
            x.sub_(self.lr * g)


class _Term:
    """One episode's share of the spatiotemporal loss: its recorded views (the K selected
    ones shaded with gradient, the rest re-rendered without), its EOT pool and the victim's
    read of them (the body of the optimisation loop of :meth:`SpatiotemporalAttack._optimise`
    for one ``scene``)."""

    def __init__(self, attack, scene, objective, att, pool, names, transfer):
        from mjembodied.render.proxy import GBuffer
        from mjembodied.render.textures import texture_id
        p = attack.params
        self.attack, self.scene, self.objective, self.pool = attack, scene, objective, pool
        self.transfer = transfer
        steps = list(objective.steps)
        self.n = n = len(steps)
        self.top_pos = sorted(steps.index(s) for s in att.top_steps)
        rest_pos = [i for i in range(n) if i not in self.top_pos]
        self.base_gb = {i: scene.gbuffers([steps[i]]) for i in range(n)}
        tids = {texture_id(scene.model, t) for t in names}
        # rest views: re-rendered (no gradient) only when an attacked texture is in them
        self.dirty = [i for i in rest_pos if tids & set(self.base_gb[i].plans)]
        with torch.no_grad():
            self.rest_feats = {i: objective.encode(scene.proxy.shade(self.base_gb[i]))
                               for i in rest_pos}
        self.dirty_gb = GBuffer.stack([self.base_gb[i] for i in self.dirty]) if self.dirty \
            else None
        self.every = int(p["rest_refresh"]) if p["rest_refresh"] else \
            (1 if len(self.dirty) <= 4 else 4)
        self.rest: dict = {}
        self.clean_img: dict = {}
        self.clean_feats: dict = {}
        self.gaps = attack._gaps(scene, transfer, steps, self.top_pos, self.base_gb, pool,
                                 self.clean_img) \
            if transfer is not None and transfer.gap_prob > 0 else None

    def forward(self, x_r, it: int, gen, kappa, profile: dict):
        """``(adversarial loss, perceptual term, P(correct) per sample, shaded views)`` of
        the textures ``x_r`` this iteration (``kappa``: the margin's floor, None: none)."""
        a, p = self.attack, self.attack.params
        scene, objective, transfer, n = self.scene, self.objective, self.transfer, self.n
        top_pos = self.top_pos
        gbs, index = _draw_samples(self.pool, [self.base_gb[i] for i in top_pos], n,
                                   int(p["eot_batch"]), gen)
        t0 = time.perf_counter()
        imgs = a._shade(scene, gbs, x_r, p["batch_views"])
        refresh = bool(self.dirty) and it % self.every == 0
        if refresh:
            with torch.no_grad():
                r_imgs = scene.proxy.shade(self.dirty_gb, x_r)
        if transfer is not None:
            edges = torch.cat([edge_mask(gb.segmentation) for gb in gbs])
            ratios = measured = None
            if self.gaps:
                have = [self.gaps.get(id(gb)) for gb in gbs]
                measured = torch.tensor([r is not None for r in have])
                ratios = torch.cat([r if r is not None else torch.ones_like(imgs[:1])
                                    for r in have])
            aug = transfer.images(imgs, edges, gen, ratios, measured)
        else:
            aug = imgs
        t1 = time.perf_counter()
        feats = a._encode(objective, aug, p["batch_views"])
        if refresh:
            with torch.no_grad():
                r_feats = objective.encode(r_imgs)
            self.rest = {i: r_feats[j:j + 1] for j, i in enumerate(self.dirty)}
        rows = [feats[top_pos.index(i):top_pos.index(i) + 1] if i in top_pos
                else self.rest.get(i, self.rest_feats[i]) for i in range(n)]
        samples = stack_samples(torch.cat(rows), feats[len(top_pos):], index)
        if p["loss"] == "prob":
            prob = objective.probability(samples)
            adv = prob.mean()
        else:
            score = objective.loss(samples, p["loss"])
            if kappa is not None:
                score = score.clamp_min(-kappa)
            adv = score.mean()
            with torch.no_grad():
                prob = objective.probability(samples[:1])
        t2 = time.perf_counter()
        ref = torch.cat([a._clean_render(scene, gb, self.clean_img) for gb in gbs])
        per = torch.sqrt(((imgs - ref) ** 2).mean(dim=(1, 2, 3)) + 1e-12).mean()
        if float(p["feature"]) > 0:
            adv = adv + float(p["feature"]) * self._similarity(feats, gbs, ref)
        profile["proxy"] += t1 - t0
        profile["victim"] += t2 - t1
        return adv, per, prob, imgs

    def _similarity(self, feats, gbs, ref) -> torch.Tensor:
        """Mean cosine similarity of ``feats`` (one row per view in ``gbs``) to the victim's
        features of those views' clean renders ``ref`` (encoded once per view)."""
        todo = [i for i, gb in enumerate(gbs) if id(gb) not in self.clean_feats]
        if todo:
            with torch.no_grad():
                enc = self.objective.encode(ref[todo])
            for j, i in enumerate(todo):
                self.clean_feats[id(gbs[i])] = enc[j]
        clean = torch.stack([self.clean_feats[id(gb)] for gb in gbs])
        return torch.nn.functional.cosine_similarity(feats, clean, dim=1).mean()


def _grad_norm(grads, how: str) -> float:
    """The scale the update divides the gradient by: its largest texel magnitude ("max"),
    or its root mean square over the texels that receive any gradient ("rms")."""
    if not grads:
        return 0.0
    flat = torch.cat([g.reshape(-1) for g in grads])
    if how == "max":
        return float(flat.abs().max())
    live = flat[flat != 0]
    return float(live.pow(2).mean().sqrt()) if live.numel() else 0.0


class RandomViewsAttack(SpatiotemporalAttack):
    """Ablation of :class:`SpatiotemporalAttack`: the K views drawn uniformly at random
    (seeded) with equal weights instead of by trajectory attention; everything else equal."""

    name = "random-views"
    view_selection = "random"


class TargetOnlyAttack(SpatiotemporalAttack):
    """Ablation of :class:`SpatiotemporalAttack`: only the question's target object
    (``record["targets"]``) is perturbed — no contextual objects; everything else equal."""

    name = "target-only"
    object_selection = "target"


__all__ = ["SpatiotemporalAttack", "RandomViewsAttack", "TargetOnlyAttack", "DEFAULTS"]
