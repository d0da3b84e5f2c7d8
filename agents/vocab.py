"""Word and answer vocabularies, stored in checkpoints as plain lists of strings."""

from __future__ import annotations

import re

import torch

from mjembodied.errors import did_you_mean

PAD, UNK = "<pad>", "<unk>"
_TOKEN = re.compile(r"[a-z0-9]+")


def tokenize(text: str) -> list[str]:
    """Lower-case word tokens of ``text`` (punctuation dropped): ``"What color is the sofa?"``
    → ``["what", "color", "is", "the", "sofa"]``."""
    if not isinstance(text, str):
        raise ValueError(f"a question must be a string, got {type(text).__name__}")
    return _TOKEN.findall(text.lower())


class Vocab:
    """An ordered list of tokens; index 0 is ``<pad>``, 1 is ``<unk>`` for word vocabularies."""

    def __init__(self, tokens: list[str]):
        self.tokens = list(tokens)
        self.index = {t: i for i, t in enumerate(self.tokens)}
        if len(self.index) != len(self.tokens):
            raise ValueError("vocabulary has duplicate tokens")

    @classmethod
    def for_words(cls, texts) -> "Vocab":
        words = sorted({w for t in texts for w in tokenize(t)})
        return cls([PAD, UNK] + words)

    def __len__(self) -> int:
        return len(self.tokens)

    def encode(self, text: str, length: int | None = None) -> torch.Tensor:
        """int64 ``(L,)`` token ids; unknown words → ``<unk>``; padded / cut to ``length``."""
        unk = self.index.get(UNK, 0)
        ids = [self.index.get(w, unk) for w in tokenize(text)] or [unk]
        if length is not None:
            ids = (ids + [0] * length)[:length]
        return torch.tensor(ids, dtype=torch.long)

    def encode_batch(self, texts) -> torch.Tensor:
        """int64 ``(B, Lmax)`` padded with 0."""
        rows = [self.encode(t) for t in texts]
        out = torch.zeros(len(rows), max(len(r) for r in rows), dtype=torch.long)
        for i, r in enumerate(rows):
            out[i, :len(r)] = r
        return out

    def id_of(self, token: str) -> int:
        """Index of an answer / class name; ``ValueError`` with close names if unknown."""
        if token not in self.index:
            hint = did_you_mean(token, self.tokens)
            raise ValueError(f"unknown label {token!r}{'; ' + hint if hint else ''} (known: {len(self.tokens)} labels)")
        return self.index[token]
