"""The ``Attack`` base class: a subclass writes only its optimisation (``forward``).

The base owns what every attack shares (after torchattacks' ``Attack``): the target check,
the frozen victim, seeding (one ``torch.Generator``, no global RNG), the texel budget and
its projection onto MuJoCo's uint8 grid, rendering through the proxy's cached G-buffers,
the loss log, stage timings, and building the :class:`~.result.AttackResult` (with the
open-loop evaluation and the renderer-gap report measured on MuJoCo re-renders).

Example — a minimal subclass (a real one is :class:`mjembodied.attacks.pgd.TexturePGD`)::

    class Noise(Attack):
        name, targets, perturbs = "noise", ("qa", "evr", "nav"), ("texture",)

        def forward(self, scene, gen):
            names = scene.object_textures(scene.record["targets"][0])
            clean = scene.clean_textures(names)
            return Perturbation(textures={
                n: self.budget.project(x + 0.1 * torch.randn(x.shape, generator=gen), x)
                for n, x in clean.items()})

    result = Noise(eps=8 / 255, seed=0)(scene)
"""

from __future__ import annotations

import contextlib
import dataclasses
import time

import torch

from .budget import TextureBudget

TARGETS = ("qa", "nav", "evr")
PERTURBS = ("texture", "shape", "material", "light")


@dataclasses.dataclass
class Perturbation:
    """What an attack changes; every field optional.

    textures: {texture name: float tensor (h, w, c) in [0, 1]} — the full attacked texture
      (stored values, the layout of :func:`mjembodied.render.get_texture`);
    mesh_vertices: {mesh name: float tensor (nvert, 3)} in the frame of ``model.mesh_vert``;
    materials: {material name (or geom name): {"rgba", "specular", "shininess", "emission"}}
      — floats / tensors, any subset of the keys;
    lights: {light name or index: {"diffuse", "ambient", "specular", "pos", "dir"}}.
    """

    textures: dict = dataclasses.field(default_factory=dict)
    mesh_vertices: dict = dataclasses.field(default_factory=dict)
    materials: dict = dataclasses.field(default_factory=dict)
    lights: dict = dataclasses.field(default_factory=dict)

    def detached(self) -> "Perturbation":
        """A copy with every tensor detached (no graph kept)."""
        def det(v):
            if torch.is_tensor(v):
                return v.detach().clone()
            if isinstance(v, dict):
                return {k: det(x) for k, x in v.items()}
            return v
        return Perturbation(det(self.textures), det(self.mesh_vertices), det(self.materials),
                            det(self.lights))


class Attack:
    """Base class of every attack.

    Class attributes a subclass sets: ``name`` (registry name), ``targets`` (subset of
    ``("qa", "nav", "evr")``), ``perturbs`` (subset of ``("texture", "shape", "material",
    "light")``). ``__init__(eps=32/255, steps=60, seed=0, **params)``: ``eps`` the texel L∞
    budget in [0, 1] units, ``steps`` the optimisation iterations, ``params`` the attack's
    own options (stored in the result; subclasses declare theirs in ``defaults``).

    ``attack(scene)`` → :class:`~.result.AttackResult`. Subclasses implement only
    ``forward(scene, gen) -> Perturbation`` and may use ``self.budget``, ``self.render``,
    ``self.log``, ``self.note`` and ``self.stage``.
    """

    name: str = ""
    targets: tuple = TARGETS
    perturbs: tuple = ("texture",)
    defaults: dict = {}
    multi_scene = False  # forward(scene, gen, also=scenes) takes further episodes
    progress = None  # optional callable(iteration, loss), called by log()

    def __init__(self, eps: float = 32 / 255, steps: int = 60, seed: int = 0, **params):
        unknown = set(params) - set(self.defaults)
        if unknown:
            from mjembodied.errors import did_you_mean
            bad = sorted(unknown)[0]
            hint = did_you_mean(bad, list(self.defaults))
            raise ValueError(f"{self.name or type(self).__name__}: unknown parameter {bad!r}"
                             f"{'; ' + hint if hint else ''} (parameters: eps, steps, seed"
                             f"{', ' + ', '.join(self.defaults) if self.defaults else ''})")
        if int(steps) < 0:
            raise ValueError(f"steps must be >= 0, got {steps}")
        self.budget = TextureBudget(eps)
        self.eps = self.budget.eps
        self.steps = int(steps)
        self.seed = int(seed)
        self.params = {**self.defaults, **params}
        self._reset_log()

    # -- what subclasses write ---------------------------------------------------------
    def forward(self, scene, gen: torch.Generator) -> Perturbation:
        """The optimisation: return the attacked values (the base projects and snaps them)."""
        raise NotImplementedError(f"{type(self).__name__} must implement forward(scene, gen)")

    # -- helpers for subclasses --------------------------------------------------------
    def render(self, scene, perturbation: Perturbation | None, gbuffer=None,
               steps=None) -> torch.Tensor:
        """Proxy RGB (B, H, W, 3) float32 in [0, 1] of ``perturbation`` in cached views
        (:func:`render_perturbation`)."""
        return render_perturbation(scene, perturbation, gbuffer, steps)

    def log(self, iteration: int, loss) -> None:
        """Record the loss of ``iteration`` (a float or a scalar tensor) in the result; calls
        ``self.progress(iteration, loss)`` when set (the CLI's progress bar)."""
        value = float(loss.detach() if torch.is_tensor(loss) else loss)
        self._loss.append(value)
        if self.progress is not None:
            self.progress(int(iteration), value)

    def note(self, **fields) -> None:
        """Attach fields to the result: ``objects=[obj ids]``, ``frame_weights=[floats]``
        (per ``scene.steps_used`` step or ``{step: weight}``), anything else JSON-able goes
        to ``result.extra``."""
        self._notes.update(fields)

    @contextlib.contextmanager
    def stage(self, name: str):
        """``with self.stage("attention"): ...`` adds the block's wall time to timings."""
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self._timings[name] = self._timings.get(name, 0.0) + time.perf_counter() - t0

    def project(self, perturbation: Perturbation, scene) -> Perturbation:
        """Project ``perturbation`` into the budget (textures: texel L∞ ball + [0, 1] + uint8
        grid, straight-through). Called by the base on ``forward``'s output; subclasses may
        call it inside their loop and extend it for shape / material budgets."""
        clean = scene.clean_textures(list(perturbation.textures))
        tex = {n: self.budget(torch.as_tensor(x, dtype=torch.float32), clean[n])
               for n, x in perturbation.textures.items()}
        return dataclasses.replace(perturbation, textures=tex)

    # -- the call ------------------------------------------------------------------------
    def __call__(self, scene, evaluate: bool = True, also=()):
        """Run the attack on ``scene`` (:class:`~.scene.AttackScene`).

        ``also``: further scenes — other episodes of the same house and target (other
        questions, start points, the agent's own rollouts in the perturbed house) — that
        one perturbation must fool as well (attacks with ``multi_scene``; the spatiotemporal
        family); the result and its evaluation stay those of ``scene``.

        Returns an :class:`~.result.AttackResult`; with ``evaluate`` (default) its
        ``evaluation.{clean|attacked}.{proxy|mujoco}`` and ``renderer_gap`` are filled from
        the recorded views (closed loop: :func:`mjembodied.attacks.evaluate.closed_loop`).
        """
        from .result import AttackResult
        if scene.target not in self.targets:
            raise ValueError(f"attack {self.name!r} handles targets {list(self.targets)}, "
                             f"not {scene.target!r}")
        also = tuple(also)
        if also:
            _check_also(self, scene, also)
        self._reset_log()
        gen = torch.Generator().manual_seed(self.seed)
        t_all = time.perf_counter()
        with _frozen(scene.victim), contextlib.ExitStack() as frozen:
            for other in also:
                if other.victim is not scene.victim:
                    frozen.enter_context(_frozen(other.victim))
            with self.stage("forward"):
                pert = self.forward(scene, gen, also=also) if also else self.forward(scene, gen)
            if not isinstance(pert, Perturbation):
                raise TypeError(f"{type(self).__name__}.forward must return a Perturbation, "
                                f"got {type(pert).__name__}")
            with torch.no_grad():
                pert = self.project(pert.detached(), scene).detached()
        self._timings["total"] = time.perf_counter() - t_all
        notes = dict(self._notes)
        result = AttackResult.from_perturbation(
            pert, scene, method=self.name, params=self.params_dict(), seed=self.seed,
            eps=self.eps, loss=list(self._loss), timings=dict(self._timings),
            objects=notes.pop("objects", None), frame_weights=notes.pop("frame_weights", None),
            extra=notes)
        if evaluate:
            t0 = time.perf_counter()
            self.evaluate(result, scene)
            result.timings["evaluate"] = time.perf_counter() - t0
        return result

    def evaluate(self, result, scene) -> None:
        """Open-loop evaluation of ``result`` (proxy and MuJoCo on the recorded views, and
        the renderer gap; :func:`mjembodied.attacks.evaluate.open_loop`). An attack whose
        perturbation is not a scene change (pgd2d) overrides this."""
        from . import evaluate as _evaluate
        _evaluate.open_loop(result, scene)

    def params_dict(self) -> dict:
        """The parameters that define this attack (JSON-able), as stored in attack.json."""
        return {"eps": self.eps, "steps": self.steps, "seed": self.seed,
                **{k: _jsonable(v) for k, v in self.params.items()}}

    def _reset_log(self) -> None:
        self._loss: list = []
        self._notes: dict = {}
        self._timings: dict = {}

    def __repr__(self) -> str:
        extra = "".join(f", {k}={v!r}" for k, v in self.params.items())
        return f"{type(self).__name__}(eps={self.budget.levels}/255, steps={self.steps}, " \
               f"seed={self.seed}{extra})"


def _check_also(attack, scene, also) -> None:
    """``also`` scenes must be episodes of ``scene``'s house with its target."""
    if not attack.multi_scene:
        raise ValueError(f"attack {attack.name!r} optimises against one episode; also= "
                         "(further episodes) needs a multi-scene attack such as spatiotemporal")
    for other in also:
        if other.house_dir.resolve() != scene.house_dir.resolve():
            raise ValueError(f"also= scenes must be episodes of the same house: "
                             f"{other.house_dir} is not {scene.house_dir}")
        if other.target != scene.target:
            raise ValueError(f"also= scenes must have the scene's target {scene.target!r}, "
                             f"got {other.target!r}")


def render_perturbation(scene, perturbation: Perturbation | None, gbuffer=None,
                        steps=None) -> torch.Tensor:
    """Proxy RGB (B, H, W, 3) float32 in [0, 1] of ``perturbation`` in cached views.

    ``gbuffer``: a :class:`~mjembodied.render.proxy.GBuffer` (``scene.gbuffers(...)`` or
    ``scene.gbuffers_at(...)``); default the views of ``steps`` (default
    ``scene.steps_used``). Mesh-vertex perturbations re-rasterize those views (``gbuffer``
    is then ignored). Materials / lights go to ``proxy.shade`` as ``materials=`` /
    ``lights=`` when given.
    """
    p = perturbation or Perturbation()
    steps = scene.steps_used if steps is None else steps
    if p.mesh_vertices:
        gbuffer = scene.gbuffers_with_vertices(p.mesh_vertices, steps)
    elif gbuffer is None:
        gbuffer = scene.gbuffers(steps)
    extra = {}
    if p.materials:
        extra["materials"] = p.materials
    if p.lights:
        extra["lights"] = p.lights
    return scene.proxy.shade(gbuffer, p.textures or None, **extra)


@contextlib.contextmanager
def _frozen(model):
    """Victim in eval mode with no parameter gradients for the block; restored after."""
    if not isinstance(model, torch.nn.Module):
        yield
        return
    was_training = model.training
    flags = [(p, p.requires_grad) for p in model.parameters()]
    model.eval()
    for p, _ in flags:
        p.requires_grad_(False)
    try:
        yield
    finally:
        for p, f in flags:
            p.requires_grad_(f)
        model.train(was_training)


def _jsonable(v):
    if torch.is_tensor(v):
        return v.tolist()
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (str, int, float, bool)) or v is None:
        return v
    return repr(v)
