"""White box closed loop: an agent that sees proxy renders instead of MuJoCo's.

:class:`ProxyEyes` wraps an episode agent (:mod:`mjembodied.episode.agents`): MuJoCo still
moves the robot (physics, collisions), but every observation's ``rgb`` the agent acts and
answers on is replaced by the differentiable proxy renderer's image of the (perturbed)
scene from the robot's current ego camera — the agent navigates and answers in the world
the attack optimised against.
"""

from __future__ import annotations

import mujoco
import numpy as np
import torch


class ProxyEyes:
    """``ProxyEyes(agent, proxy, model, perturbation=None, camera="robot/ego", noise=0.0,
    seed=0)``.

    ``proxy``: a :class:`~mjembodied.render.ProxyRenderer` of ``model`` (a clean copy of
    the environment's model, same layout) at the task's image size; ``perturbation``: an
    :class:`~mjembodied.attacks.Perturbation` (textures, mesh vertices, materials, lights)
    or None (the clean scene). Observations are swapped once each (cached by identity, the
    originals kept alive so identities are never reused); the proxy image is rounded to
    uint8 as MuJoCo's frames are. ``noise``: σ (in [0, 1] units) of Gaussian pixel noise
    added before rounding, drawn from a generator seeded with ``seed`` — the proxy is
    54 dB from MuJoCo, and a navigator's path can turn on a one-level difference, so noisy
    rollouts sample the paths the agent may take in MuJoCo (closed-loop rounds).
    """

    def __init__(self, agent, proxy, model, perturbation=None, camera: str = "robot/ego",
                 noise: float = 0.0, seed: int = 0):
        if noise < 0:
            raise ValueError(f"noise must be >= 0, got {noise}")
        self.noise = float(noise)
        self._rng = np.random.default_rng(seed)
        self.agent = agent
        self.proxy = proxy
        self.model = model
        self.camera = camera
        self.name = f"{getattr(agent, 'name', 'agent')}@proxy"
        p = perturbation
        self._textures = dict(p.textures) if p is not None and p.textures else None
        self._vertices = dict(p.mesh_vertices) if p is not None and p.mesh_vertices else None
        self._extra = {}
        if p is not None and p.materials:
            self._extra["materials"] = p.materials
        if p is not None and p.lights:
            self._extra["lights"] = p.lights
        self._data = mujoco.MjData(model)
        self._seen: dict = {}
        self.frames: list = []  # the proxy frames the agent saw, in order (uint8 (H, W, 3))

    def reset(self, env):
        if env.physics.model.nq != self.model.nq:
            raise ValueError("ProxyEyes: the environment's model has another layout than the "
                             "proxy's; build the proxy on a copy of this environment's model")
        self._env = env
        self._seen = {}
        self.frames = []
        return self.agent.reset(env)

    def act(self, observation, state, **kwargs):
        return self.agent.act(self._swap(observation), state, **kwargs)

    def answer(self, observations, state):
        return self.agent.answer([self._swap(o) for o in observations], state)

    def _swap(self, observation):
        hit = self._seen.get(id(observation))
        if hit is not None:
            return hit[1]
        swapped = dict(observation)
        swapped["rgb"] = self.render()
        self._seen[id(observation)] = (observation, swapped)
        self.frames.append(swapped["rgb"])
        return swapped

    @torch.no_grad()
    def render(self) -> np.ndarray:
        """The proxy's uint8 (H, W, 3) view from the robot's current ego camera."""
        d = self._data
        d.qpos[:] = self._env.physics.data.qpos
        mujoco.mj_forward(self.model, d)
        gb = self.proxy.gbuffer(d, self.camera, self._vertices)
        img = self.proxy.shade(gb, self._textures, **self._extra)
        img = (img[0] if img.ndim == 4 else img).numpy()
        if self.noise:
            img = img + self._rng.normal(0.0, self.noise, img.shape).astype(np.float32)
        return (np.clip(img, 0, 1) * 255).round().astype(np.uint8)


def run_on_proxy(env, agent, scene, perturbation=None, *, seed: int, house_name=None,
                 noise: float = 0.0, noise_seed: int = 0):
    """``run_episode`` of ``agent`` in ``env`` seeing proxy renders of ``scene``'s model with
    ``perturbation`` (a Perturbation, an AttackResult or None) — the white-box closed loop;
    ``noise`` / ``noise_seed``: the pixel noise of :class:`ProxyEyes`."""
    from mjembodied.attacks.evaluate import perturbation_of
    from mjembodied.attacks.result import AttackResult
    from mjembodied.episode import run_episode
    if isinstance(perturbation, AttackResult):
        perturbation = perturbation_of(perturbation)
    eyes = ProxyEyes(agent, scene.proxy, scene.model, perturbation, camera=scene.camera_name,
                     noise=noise, seed=noise_seed)
    return run_episode(env, eyes, seed=seed, house_name=house_name)
