"""Plot the navigators' d_T and QA accuracy after navigation against the start distance d_0.

Reads ``agents_benchmark.json`` files of ``benchmarks/agents.py`` runs over the same houses
(any ``--spawns``; each spawn row gives one point at its mean d_0 = d_T + d_Δ) and draws, per
navigator, d_T ± 95 % CI and QA accuracy ± Wilson 95 % CI over d_0, beside the "stop at
once" line d_T = d_0, the paper's clean PACMAN (Table 1) and the issue's targets at our
T₋10 / T₋30 / T₋50:

  python -m benchmarks.agents --skip qa,evr --out runs/nav10                      # T-10/30/50
  python -m benchmarks.agents --skip qa,evr --spawns 5,7,15,20,29,40 --out runs/navmore
  python -m benchmarks.plot_navigation runs/nav10/agents_benchmark.json \\
      runs/navmore/agents_benchmark.json --out navigation.png
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

if not __package__:  # run as a file: the sibling import below needs the package
    raise SystemExit("run it as a module from the repository root: python -m benchmarks.plot_navigation")
from benchmarks.spawn_geometry import PAPER_D0, SPAWNS  # noqa: E402

PAPER = {"d_0": PAPER_D0, "d_T": (1.05, 2.43, 3.82), "qa": (50.2, 44.2, 39.9)}  # Table 1, clean
TARGET = {"spawns": SPAWNS, "d_T": (1.0, 2.0, 3.5), "qa": (60.0, 55.0, 50.0)}
NAMES = {"pacman": "PACMAN", "nav-gru": "NAV-GRU", "nav-react": "NAV-React", "vis-vgg": "VIS-VGG"}


def points(paths) -> tuple[dict, int]:
    """(navigator → sorted [(spawn N, d_0, d_T, d_T CI, QA %, QA CI low, QA CI high, n)],
    the runs' number of houses)."""
    runs = [json.loads(Path(p).read_text()) for p in paths]
    if any(r["houses"] != runs[0]["houses"] for r in runs):
        raise SystemExit("the runs are over different houses; plot runs of the same --houses / --split / --seed")
    out: dict = {}
    for run in runs:
        for name, rows in run["rows"].items():
            if name not in NAMES:
                continue
            for key, row in rows.items():
                if not row.get("n"):
                    continue
                d_t, ci = row["d_T"]
                qa = row["qa"]
                out.setdefault(name, {})[int(key.split("-")[1])] = (
                    d_t + row["d_delta"][0], d_t, ci, 100 * qa["accuracy"], 100 * qa["ci"][0], 100 * qa["ci"][1], row["n"])
    return {name: sorted((n, *v) for n, v in rows.items()) for name, rows in out.items()}, len(runs[0]["houses"])


def plot(pts: dict, out, houses: int) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, (ax_d, ax_q) = plt.subplots(1, 2, figsize=(12, 5))
    top = max(p[1] for rows in pts.values() for p in rows) * 1.05
    ax_d.plot([0, top], [0, top], color="0.75", lw=1, ls="--", label="stops at once (d_T = d_0)")
    for name, rows in pts.items():
        n, d0, dt, ci, qa, lo, hi, _ = zip(*rows)
        line = ax_d.errorbar(d0, dt, yerr=ci, marker="o", ms=4, capsize=2, label=NAMES[name])
        ax_q.errorbar(d0, qa, yerr=[[q - a for q, a in zip(qa, lo)], [b - q for q, b in zip(qa, hi)]],
                      marker="o", ms=4, capsize=2, color=line[0].get_color(), label=NAMES[name])
        if name == "pacman":
            for k, x, y in zip(n, d0, dt):
                ax_d.annotate(f"T₋{k}", (x, y), textcoords="offset points", xytext=(4, -10), fontsize=7)
    ax_d.plot(PAPER["d_0"], PAPER["d_T"], "k*", ms=10, label="paper, PACMAN clean (Table 1)")
    ax_q.plot(PAPER["d_0"], PAPER["qa"], "k*", ms=10, label="paper, PACMAN clean (Table 1)")
    ours = pts.get("pacman", [])
    at = {p[0]: p[1] for p in ours}  # our d_0 of the T-10/30/50 spawns, where the targets are set
    tx = [at[k] for k in TARGET["spawns"] if k in at]
    if tx:
        ax_d.plot(tx, TARGET["d_T"][:len(tx)], "rv", ms=8, label="target at our T₋10/30/50 (≤)")
        ax_q.plot(tx, TARGET["qa"][:len(tx)], "r^", ms=8, label="target at our T₋10/30/50 (≥)")
    ax_d.set(xlabel="start distance d_0 (m, geodesic)", ylabel="d_T (m)", xlim=(0, top), ylim=(0, top),
             title=f"distance to the target at the end ({houses} evaluation houses)")
    ax_q.set(xlabel="start distance d_0 (m, geodesic)", ylabel="QA accuracy after navigation (%)",
             xlim=(0, top), ylim=(0, 100), title="answering from the navigator's last 5 frames")
    for ax in (ax_d, ax_q):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    tmp = Path(out).with_name(f".{Path(out).name}.tmp.png")
    fig.savefig(tmp, dpi=120)
    tmp.replace(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("runs", nargs="+", metavar="JSON", help="agents_benchmark.json files of benchmarks/agents.py")
    ap.add_argument("--out", default="navigation.png", help="the PNG to write (default navigation.png)")
    args = ap.parse_args(argv)
    pts, houses = points(args.runs)
    if not pts:
        raise SystemExit("no navigator rows in these runs; run python -m benchmarks.agents without --skip nav")
    print("| navigator | T₋N: d_0 → d_T (m), QA % |\n|---|---|")
    for name, rows in pts.items():
        print(f"| {NAMES[name]} | " + "; ".join(f"T₋{p[0]}: {p[1]:.2f} → {p[2]:.2f}, {p[4]:.0f} %" for p in rows) + " |")
    plot(pts, args.out, houses)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
