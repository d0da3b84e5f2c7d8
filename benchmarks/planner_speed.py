"""Speed of the navigators' teacher-forced planner: the fused LSTM / GRU kernel that
behaviour cloning runs (``Navigator.planner_sequence``) against a Python loop of
``planner_step`` cells, forward + backward, at behaviour cloning's shapes (a batch of 16
episodes padded to 45 planner steps, the mean longest of a batch on the training data).

  python -m benchmarks.planner_speed            # prints a Markdown table
  python -m benchmarks.planner_speed --repeats 50 --steps 30

Both paths compute the same logits and gradients (to float rounding; see
tests/agents/test_agents_models.py). The ratio is measured in one run, so a noisy machine
affects both sides alike.
"""

from __future__ import annotations

import argparse
import time

import torch

from mjembodied import agents


def _loop(model, img, q, prev):
    hidden, out = None, []
    for p in range(img.shape[1]):
        logits, hidden = model.planner_step(img[:, p], q, prev[:, p], hidden)
        out.append(logits)
    return torch.stack(out, 1)


def _time(fn, repeats: int) -> float:
    fn()  # warm-up
    t0 = time.perf_counter()
    for _ in range(repeats):
        fn()
    return (time.perf_counter() - t0) / repeats


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--batch", type=int, default=16, help="episodes a batch (default 16, as in training)")
    ap.add_argument("--steps", type=int, default=45, help="planner steps a padded batch (default 45)")
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--threads", type=int, default=1, help="torch threads (default 1, as `mjembodied train`)")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    words = ["<pad>", "<unk>", "what", "color", "is", "the", "sofa"]
    print("| planner | fused (ms) | step loop (ms) | speed-up |\n|---|---|---|---|")
    for name in ("pacman", "nav-gru"):
        torch.manual_seed(0)
        model = agents.build(name, words=words).train()
        dim = model.img_fc[0].out_features + model.look.out_dim
        img = torch.randn(args.batch, args.steps, dim, requires_grad=True)
        q = model.question(model.question_tokens(["what color is the sofa"] * args.batch)).detach()
        prev = torch.randint(0, 5, (args.batch, args.steps))

        def fused():
            model.planner_sequence(img, q, prev)[0].square().sum().backward()

        def loop():
            _loop(model, img, q, prev).square().sum().backward()

        tf, tl = _time(fused, args.repeats), _time(loop, args.repeats)
        print(f"| {name} ({model.memory}) | {tf * 1e3:.1f} | {tl * 1e3:.1f} | {tl / tf:.2f}× |")
    print(f"\nbatch {args.batch} × {args.steps} steps, forward + backward, torch threads: {args.threads}, "
          f"mean of {args.repeats}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
