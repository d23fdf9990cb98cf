"""Looking for tells as an attacker would: can a memoryless reader tell two sets of
observations apart (a task's start states from its end states, or from the rest points in
the middle of an episode)? If it can, the scene or the robot carries what the task asks
the agent to remember, and a policy without memory can read it.

Three readers, each chosen on one half of the episodes and scored on the other (and the
other way round), so that picking the best of many features does not flatter the score:

- ``single``: a threshold on one feature (the best feature and threshold);
- ``pair``: a logistic regression on two features, their difference and its square (the
  difference of two features is how a tracking residual shows: a commanded pose minus a
  measured one), the best pair;
- ``logistic`` and ``knn``: the whole state vector, an L2-regularised logistic regression
  and a 9-nearest-neighbour vote.

With 100 episodes per side, a reader at chance scores 0.50 +- 0.035; tfp-bench holds every
task to <= 0.60 (``tests/test_tells.py``). Numpy only; every split is seeded.

Example:
    >>> rng = np.random.default_rng(0)
    >>> find_tells(rng.normal(size=(100, 4)), rng.normal(size=(100, 4)), list("abcd")).best[1] <= 0.6
    True
    >>> start, end = rng.normal(size=(100, 4)), rng.normal(size=(100, 4))
    >>> start[:, 3], end[:, 3] = start[:, 2], end[:, 2] + 0.01   # a residual d - c: 0, then 0.01
    >>> r = find_tells(start, end, list("abcd"))
    >>> r.accuracy["pair"] > 0.95, r.found["pair"]
    (True, 'c - d')
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

#: the observation entries a state reader sees (images and the instruction are left out)
STATE_KEYS: tuple[str, ...] = ("proprio", "tcp_pose", "tcp_command", "objects", "fixtures")
#: the pair reader fits the pairs of this many best single features, and this many pairs
#: whose difference alone separates best (the whole-vector readers see every feature)
PAIR_SINGLES = 6
PAIR_DIFFERENCES = 15


def state_vector(obs: Mapping[str, Any], keys: Sequence[str] = STATE_KEYS) -> tuple[np.ndarray, list[str]]:
    """(d,) float64: the state entries of one observation flattened in ``keys`` order (those
    it has), and a name per feature (``objects[1,2]``)."""
    values, names = [], []
    for key in keys:
        if key not in obs:
            continue
        a = np.asarray(obs[key], dtype=np.float64)
        values.append(a.ravel())
        names += [f"{key}[{','.join(map(str, i))}]" for i in np.ndindex(a.shape)] if a.ndim else [key]
    return np.concatenate(values), names


def _logistic(f: np.ndarray, y: np.ndarray, lam: float = 1.0, iters: int = 25) -> np.ndarray:
    """Weights (d + 1,) of an L2-regularised logistic regression (Newton steps) on f (n, d)."""
    fb = np.c_[f, np.ones(len(f))]
    w = np.zeros(fb.shape[1])
    reg = lam * np.diag(np.r_[np.ones(len(w) - 1), 0.0])
    for _ in range(iters):
        p = 1.0 / (1.0 + np.exp(-np.clip(fb @ w, -30, 30)))
        step = np.linalg.solve((fb.T * (p * (1 - p))) @ fb + reg + 1e-9 * np.eye(len(w)), fb.T @ (p - y) + reg @ w)
        w -= step
        if np.abs(step).max() < 1e-8:
            break
    return w


def _standardise(train: np.ndarray, test: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    mu, sd = train.mean(0), train.std(0)
    sd = np.where(sd > 1e-12, sd, 1.0)
    return (train - mu) / sd, (test - mu) / sd


def _stump_fit(x: np.ndarray, y: np.ndarray) -> tuple[float, bool]:
    """The threshold and direction on one feature x (n,) that classify y best."""
    order = np.argsort(x, kind="stable")
    xs, ys = x[order], y[order]
    # predicting 1 above a cut after position i: correct = zeros at or before i + ones after i
    zeros_before = np.r_[0, np.cumsum(ys == 0)]
    ones_after = np.r_[np.cumsum((ys == 1)[::-1])[::-1], 0]
    score = zeros_before + ones_after
    flipped = len(x) - score
    i_up, i_down = int(np.argmax(score)), int(np.argmax(flipped))
    up = score[i_up] >= flipped[i_down]
    i = i_up if up else i_down
    cut = xs[i - 1] if i == len(xs) else (xs[i] if i == 0 else 0.5 * (xs[i - 1] + xs[i]))
    return float(cut if 0 < i < len(xs) else (xs[0] - 1.0 if i == 0 else xs[-1] + 1.0)), bool(up)


def _stump_predict(x: np.ndarray, cut: float, up: bool) -> np.ndarray:
    return (x > cut) if up else (x <= cut)


def _pair_features(x: np.ndarray, i: int, j: int) -> np.ndarray:
    d = x[:, i] - x[:, j]
    return np.c_[x[:, i], x[:, j], d, d * d]


def _cv(fit_predict, groups: np.ndarray, folds: int, seed: int) -> float:
    """Accuracy of ``fit_predict(train_rows, test_rows)`` (its count of correct test rows)
    over ``folds`` folds of whole groups (``groups`` (n,): rows of one episode share one)."""
    ids = np.random.default_rng(seed).permutation(np.unique(groups))
    correct = 0
    for fold_ids in np.array_split(ids, folds):
        test = np.flatnonzero(np.isin(groups, fold_ids))
        train = np.flatnonzero(~np.isin(groups, fold_ids))
        correct += int(fit_predict(train, test))
    return correct / len(groups)


def _single_accuracies(x: np.ndarray, y: np.ndarray, g: np.ndarray, folds: int = 5) -> np.ndarray:
    """(d,) cross-validated accuracy (folds of groups ``g``) of the best threshold on each
    feature of x (n, d)."""
    accs = []
    for k in range(x.shape[1]):
        def fp(tr, te, k=k):
            cut, up = _stump_fit(x[tr, k], y[tr])
            return np.sum(_stump_predict(x[te, k], cut, up) == y[te])
        accs.append(_cv(fp, g, folds, 0) if np.ptp(x[:, k]) > 0 else 0.0)
    return np.asarray(accs)


def _pair_candidates(x: np.ndarray, y: np.ndarray, g: np.ndarray, singles: np.ndarray) -> list[tuple[int, int]]:
    """The pairs worth a logistic fit: those of the best single features, and those whose
    difference alone (a threshold on x_i - x_j) separates best (a residual)."""
    live = [c for c in range(x.shape[1]) if np.ptp(x[:, c]) > 0]
    top = [c for c in np.argsort(-singles, kind="stable")[:PAIR_SINGLES] if c in live]
    pairs = set(itertools.combinations(sorted(top), 2))
    scored = []
    for i, j in itertools.combinations(live, 2):
        d = x[:, i] - x[:, j]
        if np.ptp(d) > 0:
            def fp(tr, te, d=d):
                cut, up = _stump_fit(d[tr], y[tr])
                return np.sum(_stump_predict(d[te], cut, up) == y[te])
            scored.append((_cv(fp, g, 3, 0), (i, j)))
    scored.sort(key=lambda t: -t[0])
    pairs |= {ij for _, ij in scored[:PAIR_DIFFERENCES]}
    return sorted(pairs)


def _pair_reader(x: np.ndarray, y: np.ndarray, g: np.ndarray, pairs: list[tuple[int, int]], folds: int = 5
                 ) -> tuple[tuple[int, int], float]:
    best, best_acc = pairs[0], -1.0
    for i, j in pairs:
        f = _pair_features(x, i, j)

        def fp(tr, te, f=f):
            a, b = _standardise(f[tr], f[te])
            return np.sum((np.c_[b, np.ones(len(b))] @ _logistic(a, y[tr]) > 0) == y[te])
        acc = _cv(fp, g, folds, 0)
        if acc > best_acc:
            best, best_acc = (i, j), acc
    return best, best_acc


def _whole(method: str, xtr: np.ndarray, ytr: np.ndarray, xte: np.ndarray) -> np.ndarray:
    a, b = _standardise(xtr, xte)
    if method == "logistic":
        return np.c_[b, np.ones(len(b))] @ _logistic(a, ytr) > 0
    d = ((b[:, None] - a[None]) ** 2).sum(-1)
    return ytr[np.argsort(d, axis=1)[:, :9]].mean(axis=1) > 0.5


@dataclass(frozen=True)
class TellReport:
    """Held-out accuracy of each reader telling set a from set b.

    Attributes:
        accuracy: reader -> accuracy on the half it was not chosen on (mean of both halves).
        found: reader -> the feature(s) it chose (names), for ``single`` and ``pair``.
    """

    accuracy: dict[str, float]
    found: dict[str, str]

    @property
    def best(self) -> tuple[str, float]:
        """(reader, accuracy) of the most accurate reader."""
        name = max(self.accuracy, key=self.accuracy.get)
        return name, self.accuracy[name]

    def describe(self) -> str:
        return ", ".join(f"{k} {v:.2f}" + (f" ({self.found[k]})" if k in self.found else "")
                         for k, v in sorted(self.accuracy.items(), key=lambda kv: -kv[1]))


def find_tells(a: np.ndarray, b: np.ndarray, names: Sequence[str], seed: int = 0,
               paired: bool = False) -> TellReport:
    """How well each reader tells the rows of ``a`` (n_a, d) from those of ``b`` (n_b, d),
    features named by ``names`` (d,): chosen and fitted on one half of the rows (each set
    split in two, seeded), scored on the other half, both ways.

    ``paired``: row i of ``a`` and row i of ``b`` come from one episode (its start and its
    end, say; n_a == n_b), so both go to the same half and the same fold. Split apart, a
    reader that learns an episode's own features (where its bin stands) from one row calls
    its partner in the other half by the same label, which pushes held-out accuracy below
    chance and could hide a tell."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    if a.ndim != 2 or b.ndim != 2 or a.shape[1] != b.shape[1] or a.shape[1] != len(names):
        raise ValueError(f"expected two (n, d) arrays and d names, got {a.shape}, {b.shape} and {len(names)} names")
    if min(len(a), len(b)) < 10:
        raise ValueError(f"need at least 10 rows on each side, got {len(a)} and {len(b)}")
    if paired and len(a) != len(b):
        raise ValueError(f"paired rows need as many rows on each side, got {len(a)} and {len(b)}")
    rng = np.random.default_rng(seed)
    ia = rng.permutation(len(a))
    ib = ia if paired else rng.permutation(len(b))
    # group ids: one per episode when paired (a's row i and b's row i), else one per row
    ga, gb = np.arange(len(a)), (np.arange(len(b)) if paired else len(a) + np.arange(len(b)))
    halves = []
    for sa, sb in ((ia[: len(a) // 2], ib[: len(b) // 2]), (ia[len(a) // 2:], ib[len(b) // 2:])):
        halves.append((np.r_[a[sa], b[sb]], np.r_[np.zeros(len(sa)), np.ones(len(sb))], np.r_[ga[sa], gb[sb]]))
    scores: dict[str, list[float]] = {"single": [], "pair": [], "logistic": [], "knn": []}
    found: dict[str, list[str]] = {"single": [], "pair": []}
    for (xs, ys, gs), (xt, yt, _) in (halves, halves[::-1]):
        singles = _single_accuracies(xs, ys, gs)
        k = int(np.argmax(singles))
        cut, up = _stump_fit(xs[:, k], ys)
        scores["single"].append(float(np.mean(_stump_predict(xt[:, k], cut, up) == yt)))
        found["single"].append(names[k])
        pairs = _pair_candidates(xs, ys, gs, singles)
        if pairs:
            (i, j), _ = _pair_reader(xs, ys, gs, pairs)
            ftr, fte = _standardise(_pair_features(xs, i, j), _pair_features(xt, i, j))
            pred = np.c_[fte, np.ones(len(fte))] @ _logistic(ftr, ys) > 0
            scores["pair"].append(float(np.mean(pred == yt)))
            found["pair"].append(f"{names[i]} - {names[j]}")
        for method in ("logistic", "knn"):
            scores[method].append(float(np.mean(_whole(method, xs, ys, xt) == yt)))
    return TellReport({k: float(np.mean(v)) for k, v in scores.items() if v},
                      {k: " / ".join(dict.fromkeys(v)) for k, v in found.items() if v})
