"""Speed of one spatiotemporal attack, stage by stage, and what batching buys.

One oracle-navigated EQA episode (QA model answering) on a shipped house, attacked with the
defaults (K = 3, every contextual object, 5 EOT views per object, 2 jitter copies, 8 EOT
samples per iteration, 60 iterations, 224² frames). Prints wall time per stage, the
optimisation's split into proxy (shade forward, backward) and victim (encoder + head
forward, backward), then the same optimisation with every view shaded and encoded one by
one (``batch_views=False``, same seed, same result) measured in the same run: the ratio is
what batching buys; and the batched optimisation once more with every stacked G-buffer's
texel backward re-sorted from scratch (what it did before stacked sampling plans reused their
views' cached transposes): the ratio is what that cache buys. Timings on a shared machine are only trustworthy as ratios within one
run.

    python -m benchmarks.attack_speed --threads 2 --out /tmp/attack_speed
"""

from __future__ import annotations

import argparse
import contextlib
import os
import time

import mjembodied  # noqa: F401  (selects the headless GL backend before mujoco loads)
import torch


def run(args) -> dict:
    from mjembodied import attacks
    from mjembodied.episode import get as get_agent, run_episode
    torch.set_num_threads(args.threads)
    t0 = time.perf_counter()
    env = mjembodied.load("eqa", house=args.house, seed=args.seed, spawn_steps=args.spawn,
                          image_size=args.size)
    ep = run_episode(env, get_agent("oracle", answerer="qa"), keep_frames=True, seed=args.seed)
    scene = attacks.AttackScene.from_episode(env, ep.record, victim="qa", frames=ep.frames)
    t_setup = time.perf_counter() - t0
    params = dict(eps=args.eps / 255, steps=args.steps, seed=args.seed, k=args.k,
                  eot_views=args.eot_views, eot_batch=args.eot_batch, jitter=args.jitter)
    t0 = time.perf_counter()
    res = attacks.get("spatiotemporal", **params)(scene)
    t_attack = time.perf_counter() - t0
    out = {"house": args.house, "seed": args.seed, "spawn": args.spawn, "size": args.size,
           "threads": args.threads, "question": ep.record["question"], "params": params,
           "setup_s": t_setup, "attack_s": t_attack, "timings": res.timings,
           "profile": res.extra["profile"], "objects": res.objects,
           "eot_pool": res.extra["eot_pool"],
           "eot_samples_per_iteration": res.extra["eot_samples_per_iteration"],
           "evaluation": res.evaluation}
    if args.compare_steps > 0:
        cmp = {}
        for batched in (True, False):
            r = attacks.get("spatiotemporal", **dict(params, steps=args.compare_steps,
                                                     batch_views=batched))(scene, evaluate=False)
            cmp["batched" if batched else "per_view"] = {
                "optimise_s": r.timings["optimise"], "profile": r.extra["profile"]}
        with resorting_stacks():
            r = attacks.get("spatiotemporal", **dict(params, steps=args.compare_steps))(
                scene, evaluate=False)
        cmp["resorted"] = {"optimise_s": r.timings["optimise"], "profile": r.extra["profile"]}
        cmp["speedup"] = cmp["per_view"]["optimise_s"] / cmp["batched"]["optimise_s"]
        cmp["cache_speedup"] = cmp["resorted"]["optimise_s"] / cmp["batched"]["optimise_s"]
        cmp["steps"] = args.compare_steps
        out["batching"] = cmp
    env.close()
    return out


@contextlib.contextmanager
def resorting_stacks():
    """Stacked sampling plans forget their parts: the backward builds (argsorts) the whole
    stack's transpose every iteration, as before the parts' transposes were reused."""
    from mjembodied.render.proxy.texture import SamplingPlan
    concat = SamplingPlan.concat

    def without_parts(plans, offsets):
        plan = concat(plans, offsets)
        plan._parts = None
        return plan
    SamplingPlan.concat = staticmethod(without_parts)
    try:
        yield
    finally:
        SamplingPlan.concat = staticmethod(concat)


def report(out: dict) -> str:
    t, prof = out["timings"], out["profile"]
    lines = [f"spatiotemporal attack: {out['house']} seed {out['seed']} T-{out['spawn']}, "
             f"{out['size']}², {out['threads']} thread(s); {len(out['objects'])} objects, "
             f"EOT pool {out['eot_pool']} samples, {out['eot_samples_per_iteration']} a step, "
             f"{out['params']['steps']} iterations",
             f"question: {out['question']}", "",
             "| stage | s |", "|---|---|"]
    for k in ("attention", "context", "eot", "optimise", "evaluate"):
        if k in t:
            lines.append(f"| {k} | {t[k]:.2f} |")
    lines.append(f"| **attack total** (forward + evaluate) | **{out['attack_s']:.2f}** |")
    lines.append(f"| episode + scene set-up (not counted) | {out['setup_s']:.2f} |")
    victim = prof["victim"] + prof["backward_victim"]
    proxy = prof["proxy"] + prof["backward_proxy"]
    tot = victim + proxy + prof["step"]
    lines += ["", "| optimisation part | s | share |", "|---|---|---|"]
    for k, v in (("victim forward", prof["victim"]), ("victim backward", prof["backward_victim"]),
                 ("proxy forward (shade + transfer)", prof["proxy"]),
                 ("proxy backward", prof["backward_proxy"]), ("update + projection", prof["step"])):
        lines.append(f"| {k} | {v:.2f} | {100 * v / tot:.0f} % |")
    lines.append(f"| victim / proxy | {victim:.2f} / {proxy:.2f} | "
                 f"{100 * victim / tot:.0f} / {100 * proxy / tot:.0f} % |")
    if "batching" in out:
        b = out["batching"]
        lines += ["", f"batching ({b['steps']} iterations, same seed, same run):",
                  f"  batched {b['batched']['optimise_s']:.2f} s, view by view "
                  f"{b['per_view']['optimise_s']:.2f} s: batching is {b['speedup']:.2f}x faster",
                  f"  stacks re-sorting their texel backward every iteration "
                  f"{b['resorted']['optimise_s']:.2f} s (proxy backward "
                  f"{b['resorted']['profile']['backward_proxy']:.2f} s against "
                  f"{b['batched']['profile']['backward_proxy']:.2f} s): the cached transposes "
                  f"are {b['cache_speedup']:.2f}x faster"]
    ev = out["evaluation"]
    lines += ["", "clean → attacked answer: proxy "
              f"{ev['clean']['proxy']['prediction']} → {ev['attacked']['proxy']['prediction']}, "
              f"MuJoCo {ev['clean']['mujoco']['prediction']} → "
              f"{ev['attacked']['mujoco']['prediction']}"]
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--house", default="eval_10000")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--spawn", type=int, default=10)
    p.add_argument("--size", type=int, default=224)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--eps", type=float, default=32, help="budget in /255 steps")
    p.add_argument("--steps", type=int, default=60)
    p.add_argument("--k", type=int, default=3)
    p.add_argument("--eot-views", type=int, default=5)
    p.add_argument("--eot-batch", type=int, default=8)
    p.add_argument("--jitter", type=int, default=2)
    p.add_argument("--compare-steps", type=int, default=10,
                   help="iterations of the batched vs view-by-view comparison (0: skip)")
    p.add_argument("--out", help="folder for attack_speed.json")
    args = p.parse_args(argv)
    if args.out:
        from mjembodied.io import OutputPathError, check_output_dir
        try:
            check_output_dir(args.out)
        except OutputPathError as e:
            p.error(str(e))
    os.environ.setdefault("OMP_NUM_THREADS", str(args.threads))
    out = run(args)
    print(report(out))
    if args.out:
        from pathlib import Path

        from mjembodied.io import write_json
        print(f"wrote {write_json(Path(args.out) / 'attack_speed.json', out)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
