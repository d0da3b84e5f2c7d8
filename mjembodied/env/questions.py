"""EQA-v1 style questions over a house, answer vocabulary, tokeniser, entropy balancing.

Templates (after EQA-v1, Das et al. 2018):

- ``color``:        "what color is the {object}?"                 (object unique in the house)
- ``color_room``:   "what color is the {object} in the {room}?"   (unique in that room only)
- ``location``:     "what room is the {object} located in?"       (object unique in the house)
- ``preposition``:  "what is on the {object} in the {room}?" /
                    "what is next to the {object} in the {room}?" (object unique in the room,
                    the things on / next to it all of one category)

The navigation target of every question is the ``{object}``. Entropy balancing (EQA-v1):
over a pool of houses each question text has an answer distribution; questions whose
normalised answer entropy is below ``min_entropy`` (the answer is predictable from the
question alone) are dropped.
"""

from __future__ import annotations

import math
import re
from collections import Counter, defaultdict
from dataclasses import dataclass

from mjembodied.errors import did_you_mean

QUESTION_TYPES = ("color", "color_room", "location", "preposition")
TEMPLATES = {
    "color": "what color is the {obj}?",
    "color_room": "what color is the {obj} in the {room}?",
    "location": "what room is the {obj} located in?",
    "on": "what is on the {obj} in the {room}?",
    "next_to": "what is next to the {obj} in the {room}?",
}
PAD, UNK = "<pad>", "<unk>"
_TOKEN = re.compile(r"[a-z0-9]+|\?")


def tokenize(text: str) -> list[str]:
    """Lower-case word tokens and '?': "What color is the sofa?" → [what, color, ..., sofa, ?]."""
    return _TOKEN.findall(text.lower())


def _label(name: str) -> str:
    return str(name).replace("_", " ")


def base_vocabulary() -> dict[str, list[str]]:
    """Categories, colours and room types of the house generator (stable answer indices)."""
    try:
        from ..houses.categories import CATEGORIES
        from ..houses.floorplan import ROOM_TYPES
        from ..houses.palette import NAMES
        cats, rooms, colors = list(CATEGORIES), list(ROOM_TYPES), list(NAMES)
    except ImportError:  # generator not installed: the houses themselves define the words
        cats, rooms, colors = [], [], []
    return {"categories": sorted({_label(c) for c in cats}),
            "rooms": sorted({_label(r) for r in rooms}),
            "colors": sorted(set(colors))}


@dataclass(frozen=True)
class Question:
    type: str            # one of QUESTION_TYPES
    text: str
    answer: str
    target: str          # object id to navigate to
    room: str | None     # room id named in the question (None when not named)


class Vocabulary:
    """Answer vocabulary (sorted labels) and question word vocabulary (0 = pad, 1 = unk)."""

    def __init__(self, houses=()):
        base = base_vocabulary()
        cats, rooms, colors = set(base["categories"]), set(base["rooms"]), set(base["colors"])
        for h in houses:
            cats |= {o.category for o in h.objects}
            rooms |= {r.type for r in h.rooms}
            colors |= {o.color for o in h.objects if o.color}
        self.categories = sorted(cats)
        self.rooms = sorted(rooms)
        self.colors = sorted(colors)
        self.answers = sorted(cats | rooms | colors)
        words = set()
        for t in TEMPLATES.values():
            words |= set(tokenize(t.replace("{obj}", "").replace("{room}", "")))
        for w in self.answers:
            words |= set(tokenize(w))
        self.words = [PAD, UNK] + sorted(words)
        self._word_index = {w: i for i, w in enumerate(self.words)}
        self._answer_index = {a: i for i, a in enumerate(self.answers)}

    def answer_id(self, answer: str) -> int:
        if answer not in self._answer_index:
            hint = did_you_mean(answer, self.answers)
            raise ValueError(f"unknown answer {answer!r}" + (f"; {hint}" if hint else ""))
        return self._answer_index[answer]

    def encode(self, text: str, length: int) -> list[int]:
        """Token ids of ``text`` padded with 0 / cut to ``length``."""
        ids = [self._word_index.get(w, 1) for w in tokenize(text)]
        return (ids + [0] * length)[:length]


def generate_questions(house) -> list[Question]:
    """All template questions with a unique target and a unique answer in ``house``."""
    rooms = {r.id: r for r in house.rooms}
    by_cat = Counter(o.category for o in house.objects)
    by_room_cat = Counter((o.room, o.category) for o in house.objects)
    objs = {o.id: o for o in house.objects}
    out = []
    for o in house.objects:
        room = rooms.get(o.room)
        unique_house = by_cat[o.category] == 1
        unique_room = by_room_cat[(o.room, o.category)] == 1
        if unique_house and o.color:
            out.append(Question("color", TEMPLATES["color"].format(obj=o.category), o.color, o.id, None))
        if unique_house and room is not None:
            out.append(Question("location", TEMPLATES["location"].format(obj=o.category), room.type,
                                o.id, None))
        if room is None or not unique_room:
            continue
        if not unique_house and o.color:
            out.append(Question("color_room", TEMPLATES["color_room"].format(obj=o.category, room=room.type),
                                o.color, o.id, room.id))
        on_top = {objs[i].category for i in objs if objs[i].on == o.id}
        if len(on_top) == 1:
            out.append(Question("preposition", TEMPLATES["on"].format(obj=o.category, room=room.type),
                                on_top.pop(), o.id, room.id))
        beside = {objs[i].category for i in o.next_to if i in objs and objs[i].category != o.category}
        if len(beside) == 1:
            out.append(Question("preposition", TEMPLATES["next_to"].format(obj=o.category, room=room.type),
                                beside.pop(), o.id, room.id))
    return out


class AnswerPrior:
    """Answer distribution of each question text over a pool of houses."""

    def __init__(self, counts: dict[str, Counter] | None = None, n_houses: int = 0):
        self.counts = counts or defaultdict(Counter)
        self.n_houses = n_houses

    @classmethod
    def from_houses(cls, houses) -> "AnswerPrior":
        prior = cls(defaultdict(Counter))
        for h in houses:
            prior.n_houses += 1
            for q in generate_questions(h):
                prior.counts[q.text][q.answer] += 1
        return prior

    def normalized_entropy(self, text: str) -> float:
        """Entropy of the answers seen for ``text`` divided by log(number of distinct answers
        seen): 1 for a uniform answer, 0 when only one answer ever occurs (or text unseen)."""
        c = self.counts.get(text)
        n_answers = len(c) if c else 0
        if n_answers < 2:
            return 0.0
        total = sum(c.values())
        h = -sum(v / total * math.log(v / total) for v in c.values())
        return h / math.log(n_answers)

    def to_json(self) -> dict:
        return {"n_houses": self.n_houses, "counts": {k: dict(v) for k, v in sorted(self.counts.items())}}

    @classmethod
    def from_json(cls, data: dict) -> "AnswerPrior":
        return cls(defaultdict(Counter, {k: Counter(v) for k, v in data["counts"].items()}),
                   int(data.get("n_houses", 0)))


def balanced_questions(house, prior: AnswerPrior | None, vocab: Vocabulary,
                       min_entropy: float = 0.5, types=QUESTION_TYPES) -> list[Question]:
    """Questions of ``house`` whose normalised answer entropy in ``prior`` is ≥ ``min_entropy``
    (see :meth:`AnswerPrior.normalized_entropy`); ``prior=None`` keeps every question."""
    qs = [q for q in generate_questions(house) if q.type in types]
    if prior is None:
        return qs
    return [q for q in qs if prior.normalized_entropy(q.text) >= min_entropy]


def prior_from_seeds(seeds, progress: bool = True) -> AnswerPrior:
    """Answer prior over generated houses ``seeds`` (semantics only, nothing is saved)."""
    from tqdm import tqdm

    from .. import houses
    from .house import HouseInfo
    infos = (HouseInfo.from_dict(houses.generate(int(s)).meta(), f"seed_{s}")
             for s in tqdm(list(seeds), desc="houses", disable=not progress))
    return AnswerPrior.from_houses(infos)


def main(argv=None) -> int:
    """``python -m mjembodied.env.questions --seeds 0:300 --out FILE``: build an answer prior."""
    import argparse
    import json
    from pathlib import Path

    from ..io import write_atomic
    ap = argparse.ArgumentParser(description=main.__doc__)
    ap.add_argument("--seeds", default="0:300", help="START:STOP training seeds (default 0:300)")
    ap.add_argument("--out", required=True, help="output JSON file")
    a = ap.parse_args(argv)
    start, stop = (int(v) for v in a.seeds.split(":"))
    prior = prior_from_seeds(range(start, stop))
    data = dict(prior.to_json(), seeds=[start, stop])
    write_atomic(Path(a.out), lambda tmp: Path(tmp).write_text(json.dumps(data, indent=0) + "\n"))
    print(f"{len(prior.counts)} question texts over {prior.n_houses} houses -> {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
