"""Black-box settings: how MuJoCo renders the written-back scene when the agent is re-run.

A setting is a ``+``-joined list of tokens: ``shadows`` (every light casts shadows, 1024²
maps: the task's ``shadows=True``), ``msaa<N>`` (N× off-screen MSAA: the task's ``msaa=N``),
``jpeg<Q>`` (the attacked textures written back JPEG-compressed at quality Q, as
``AttackResult.compressed(Q)`` / ``save(image_format="jpeg")`` store them) or ``png``
(lossless, the default). Names:

- ``own`` = ``png``: what the attack saw (no shadows, no MSAA, lossless write-back);
- ``shadows_msaa`` = ``shadows+msaa4``: the renderer effects the proxy does not draw;
- ``hard`` = ``shadows+msaa4+jpeg75``: the harder black box of issue 22.

``canonical_setting("jpeg75+shadows")`` → ``"shadows+jpeg75"`` (aliases kept as written).
"""

from __future__ import annotations

import dataclasses
import re

ALIASES = {"own": "png", "shadows_msaa": "shadows+msaa4", "hard": "shadows+msaa4+jpeg75"}
_ORDER = ("shadows", "msaa", "jpeg", "png")


@dataclasses.dataclass(frozen=True)
class Setting:
    """shadows (bool), msaa (samples, 0 off), jpeg (quality 1..100 or None: PNG)."""

    shadows: bool = False
    msaa: int = 0
    jpeg: int | None = None

    def env_kwargs(self) -> dict:
        """``mjembodied.load`` keywords of the render part (shadows / msaa)."""
        return {"shadows": self.shadows, "msaa": self.msaa}


def parse_setting(name: str) -> Setting:
    """The :class:`Setting` a name or token list stands for; ValueError says what is valid."""
    text = ALIASES.get(name, name)
    shadows, msaa, jpeg = False, 0, None
    for tok in text.split("+"):
        tok = tok.strip()
        m = re.fullmatch(r"(msaa|jpeg)(\d+)", tok)
        if tok == "shadows":
            shadows = True
        elif tok == "png":
            pass
        elif m and m.group(1) == "msaa":
            msaa = int(m.group(2))
        elif m and 1 <= int(m.group(2)) <= 100:
            jpeg = int(m.group(2))
        else:
            raise ValueError(f"unknown black-box setting {name!r}: use {', '.join(ALIASES)} or "
                             "tokens shadows, msaaN, jpegQ (Q in 1..100), png joined by '+' "
                             "(e.g. shadows+msaa4+jpeg75)")
    return Setting(shadows, msaa, jpeg)


def canonical_setting(name: str) -> str:
    """An alias as it is; any other name rewritten in the token order shadows, msaa, jpeg."""
    if name in ALIASES:
        return name
    s = parse_setting(name)
    toks = (["shadows"] if s.shadows else []) + ([f"msaa{s.msaa}"] if s.msaa else []) + \
        ([f"jpeg{s.jpeg}"] if s.jpeg is not None else [])
    text = "+".join(toks) or "png"
    return next((alias for alias, full in ALIASES.items() if full == text), text)
