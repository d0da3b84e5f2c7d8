"""A deterministic, resumable epoch loop.

Every epoch ``e`` runs under ``torch.manual_seed(seed * 1000 + e)`` inside
``torch.random.fork_rng`` (so dropout and shuffling depend only on the seed and the epoch,
and the caller's global RNG is untouched); after each epoch the model, optimizer and history
are written atomically to ``resume_path``, from which a killed run continues identically.
"""

from __future__ import annotations

from pathlib import Path

import torch
from tqdm import tqdm

from mjembodied.io import write_atomic


def permutation(n: int, seed: int, epoch: int) -> torch.Tensor:
    """The shuffled order of ``n`` items for ``epoch`` under ``seed``."""
    return torch.randperm(n, generator=torch.Generator().manual_seed(seed * 1000 + epoch))


def fingerprint(model, data) -> str:
    """Short digest of a model's config and an EpisodeSet's episodes (for resume checks)."""
    import hashlib
    import json
    blob = json.dumps([model.config, [(e["start"], e["length"], e.get("question"), e.get("answer"))
                                      for e in data.episodes]], sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def train_epochs(model, optimizer, epoch_fn, epochs: int, seed: int, resume_path=None,
                 desc: str = "train", eval_fn=None, log=print, select: str | None = None,
                 fingerprint: str = "") -> list[dict]:
    """Run ``epoch_fn(epoch) -> dict`` (one pass, returns metrics such as the mean loss) for
    ``epochs`` epochs; ``eval_fn() -> dict`` after each. Returns the per-epoch history.
    Continues from ``resume_path`` when it holds an unfinished run of the same length.
    ``select``: a metric of ``eval_fn`` to maximise — the model ends with the weights of the
    best epoch (model selection on validation houses); ties keep the earlier epoch.
    ``fingerprint`` identifies the training data and model: a resume file written for other
    data is ignored (never silently continued)."""
    history, start, best = [], 0, None
    resume_path = Path(resume_path) if resume_path else None
    if resume_path and resume_path.is_file():
        blob = torch.load(resume_path, map_location="cpu", weights_only=True)
        if blob.get("epochs") == epochs and blob.get("seed") == seed and blob.get("fingerprint", "") == fingerprint:
            model.load_state_dict(blob["model"])
            optimizer.load_state_dict(blob["optimizer"])
            history, start = list(blob["history"]), int(blob["epoch"])
            best = blob.get("best")
            log(f"{desc}: resuming from {resume_path} after epoch {start}/{epochs}")
        else:
            log(f"{desc}: ignoring {resume_path} (written for another run)")
    bar = tqdm(range(start, epochs), desc=desc, unit="epoch", initial=start, total=epochs, leave=False)
    for epoch in bar:
        with torch.random.fork_rng():
            torch.manual_seed(seed * 1000 + epoch)
            model.train()
            stats = dict(epoch_fn(epoch))
            if eval_fn is not None:
                model.eval()
                with torch.no_grad():
                    stats.update(eval_fn())
        stats["epoch"] = epoch + 1
        history.append({k: float(v) for k, v in stats.items()})
        if select and select in stats and (best is None or stats[select] > best["score"]):
            best = {"score": float(stats[select]), "epoch": epoch + 1,
                    "state": {k: v.detach().clone() for k, v in model.state_dict().items()}}
        bar.set_postfix({k: f"{v:.3f}" for k, v in stats.items() if k != "epoch"})
        if resume_path:
            blob = {"model": model.state_dict(), "optimizer": optimizer.state_dict(),
                    "history": history, "epoch": epoch + 1, "epochs": epochs, "seed": seed,
                    "fingerprint": fingerprint}
            if best is not None:
                blob["best"] = best
            write_atomic(resume_path, lambda tmp: torch.save(blob, tmp))
    bar.close()
    if best is not None:
        model.load_state_dict(best["state"])
        log(f"{desc}: kept epoch {best['epoch']} ({select} = {best['score']:.4f})")
    return history
