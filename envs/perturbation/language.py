"""The ``language`` dimension's paraphrases: a fixed grammar, no language model, so the
same seed gives the same sentence offline.

An edit is one of: a word or phrase swapped for a synonym (``SYNONYMS``), a number
written out ("3" -> "three"), a polite prefix or a suffix. Level L makes L edits at
distinct places; meaning is kept (colours, counts, objects and relations are never
dropped or swapped for one another).
"""

from __future__ import annotations

import re

import numpy as np

#: phrase -> paraphrases; matched as whole words, longest phrases first
SYNONYMS: dict[str, tuple[str, ...]] = {
    "pick up": ("grab", "lift", "take"), "put": ("place", "set", "move"), "place": ("put", "set"),
    "swap": ("exchange", "switch"), "tap": ("touch", "press"), "turn on": ("switch on", "start"),
    "open": ("pull open",), "close": ("shut", "push closed"),
    "block": ("cube", "brick"), "blocks": ("cubes", "bricks"), "bin": ("box", "container"),
    "bowl": ("dish",), "basket": ("hamper",), "mark": ("marker", "target"), "puck": ("disc",),
    "into": ("in",), "on top of": ("onto",), "under": ("below", "beneath"), "next to": ("beside",),
    "between": ("in between",), "when": ("at the moment",), "both": ("each of",),
}
NUMBERS = {"1": "one", "2": "two", "3": "three", "4": "four", "5": "five", "6": "six", "7": "seven", "8": "eight",
           "9": "nine", "10": "ten"}
PREFIXES: tuple[str, ...] = ("please", "now", "could you", "go ahead and")
SUFFIXES: tuple[str, ...] = ("for me", "carefully", "right away")


def paraphrase(text: str, edits: int, rng: np.random.Generator) -> tuple[str, list[str]]:
    """(``text`` with ``edits`` edits, the edits made). Fewer are made only when the
    sentence has fewer places to edit (every sentence has at least the prefix and suffix).

    Example:
        >>> s, made = paraphrase("put 3 blocks into the bin", 2, np.random.default_rng(0))
        >>> len(made), s != "put 3 blocks into the bin"
        (2, True)
    """
    words = text.split()
    spans: list[tuple[int, int, tuple[str, ...]]] = []   # (first word, word count, options)
    taken: set[int] = set()
    for phrase in sorted(SYNONYMS, key=lambda p: -len(p.split())):
        n = len(phrase.split())
        for i in range(len(words) - n + 1):
            if " ".join(w.lower() for w in words[i:i + n]) == phrase and not taken & set(range(i, i + n)):
                spans.append((i, n, SYNONYMS[phrase]))
                taken |= set(range(i, i + n))
    for i, w in enumerate(words):
        if w in NUMBERS and i not in taken:
            spans.append((i, 1, (NUMBERS[w],)))
    places = [("span", k) for k in range(len(spans))] + [("prefix", 0), ("suffix", 0)]
    chosen = [places[j] for j in sorted(rng.permutation(len(places))[:edits])]
    out = list(words)
    made: list[str] = []
    picked: dict[tuple[str, ...], str] = {}   # one synonym per phrase: both "block"s become "cube"s
    for kind, k in sorted(chosen, key=lambda c: -spans[c[1]][0] if c[0] == "span" else 0):
        if kind == "span":
            i, n, options = spans[k]
            new = picked.setdefault(options, options[int(rng.integers(len(options)))])
            made.append(f"{' '.join(words[i:i + n])} -> {new}")
            out[i:i + n] = [new]
    sentence = " ".join(out)
    for kind, _ in chosen:
        if kind == "prefix":
            p = PREFIXES[int(rng.integers(len(PREFIXES)))]
            sentence = f"{p} {sentence}"
            made.append(f"prefix '{p}'")
        elif kind == "suffix":
            s = SUFFIXES[int(rng.integers(len(SUFFIXES)))]
            sentence = f"{sentence} {s}"
            made.append(f"suffix '{s}'")
    return re.sub(r"\s+", " ", sentence).strip(), made
