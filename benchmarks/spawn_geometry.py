"""How far T₋10 / T₋30 / T₋50 spawns start from the target (d_0) under other action lattices.

A T₋N spawn is N oracle actions from the target's viewing area, so its distance depends on
the forward step and the turn. The paper's EQA spawns start d_0 = 1.15 / 2.88 / 5.68 m away
(d_T + d_Δ of its Table 1); ours (0.25 m, 30°) start farther. This prints the mean geodesic
d_0 of EQA spawns in evaluation houses for each lattice:

  python -m benchmarks.spawn_geometry                 # 6 houses, 4 spawns each per distance
  python -m benchmarks.spawn_geometry --houses 12 --lattice 0.25,30 --lattice 0.25,9
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np

PAPER_D0 = (1.15, 2.88, 5.68)
SPAWNS = (10, 30, 50)


def spawn_list(text: str) -> tuple:
    """``--spawns`` → positive action counts, e.g. "10,30,50" → (10, 30, 50)."""
    vals = tuple(int(v) for v in text.split(",") if v.strip().isdigit())
    if not vals or len(vals) != len(text.split(",")) or min(vals) < 1:
        raise argparse.ArgumentTypeError(f"expected positive action counts like 10,30,50, got {text!r}")
    return vals


def mean_d0(seeds, forward: float, turn: float, per_house: int, spawns=SPAWNS) -> dict:
    import mjembodied
    from mjembodied.houses import path as house_path
    from mjembodied.nav.world import SpawnError
    out = {n: [] for n in spawns}
    for seed in seeds:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            env = mjembodied.load("eqa", house=house_path(seed), seed=seed, forward_step=forward,
                                  turn_degrees=turn, image_size=32)
        try:
            for n in spawns:
                env.task.spawn_steps = n
                for _ in range(per_house):
                    try:
                        ts = env.reset()
                    except SpawnError:
                        continue
                    out[n].append(env.task.distance(ts.observation["pose"]))
        finally:
            env.close()
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--houses", type=int, default=6, help="evaluation houses, seeds 10000 on (default 6)")
    ap.add_argument("--per-house", type=int, default=4, help="spawns per house and distance (default 4)")
    ap.add_argument("--lattice", action="append", metavar="FORWARD_M,TURN_DEG",
                    help="a lattice to measure (repeatable; default 0.25,30 0.25,9 0.1,9)")
    ap.add_argument("--spawns", type=spawn_list, default=SPAWNS,
                    help="comma list of spawn distances N (actions) to measure (default 10,30,50); "
                         "e.g. 5,6,7,14,15,16,28,29,30 to find the N whose d_0 matches the paper's")
    args = ap.parse_args(argv)
    spawns = args.spawns
    lattices = [tuple(float(v) for v in s.split(",")) for s in (args.lattice or ["0.25,30", "0.25,9", "0.1,9"])]
    seeds = range(10000, 10000 + args.houses)
    t0 = time.time()
    names = " / ".join(f"T₋{n}" for n in spawns)
    print(f"| forward (m) | turn (°) | d_0 {names} (m) | spawns |")
    print("|---|---|---|---|")
    for forward, turn in lattices:
        d = mean_d0(seeds, forward, turn, args.per_house, spawns)
        print(f"| {forward:g} | {turn:g} | " + " / ".join(f"{np.mean(d[n]):.2f}" for n in spawns)
              + " | " + " / ".join(str(len(d[n])) for n in spawns) + " |", flush=True)
    print("| paper (EQA-v1, Table 1 d_T + d_Δ), T₋10 / T₋30 / T₋50 | | "
          + " / ".join(f"{v:.2f}" for v in PAPER_D0) + " | |")
    print(f"\n{args.houses} houses (seeds {seeds[0]}–{seeds[-1]}), {time.time() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
