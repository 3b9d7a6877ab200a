"""Does the music of the release tell which figure comes next? Two checks beside the k-fold table.

1. **A music reranker over the floor.** The floor's n-gram log-probabilities plus a
   log-linear term ``x_t @ W`` (per token, L2-penalised), fitted on the training side of
   each fold with n-gram scores cross-fitted over 5 inner folds (so the reranker learns
   what the grammar misses, not how the grammar memorised its own training dances).
   ``x_t``: the step's relative position in the dance (non-music), and with music its
   bar position, the track-normalised beat, onset and downbeat activations at the step
   and the chroma change across it. Generated with the expert's number of steps, greedy.
   The penalty is swept and every value is shown: the best of them is an upper bound of
   what this reranker could do, since choosing it looked at the held-out dances.
2. **Repeated music, repeated figure?** For every step after the first, the earlier step
   of the same dance whose music (track-normalised chroma and activations over the next
   ``WINDOW_BEATS`` beats) is most similar: how often the expert dances the same CAU
   there, by similarity quartile.
3. **How far back does the grammar reach?** The floor's n-gram at orders 2 to 6 (the
   floor is order 4), the same folds and setting: where a longer context stops helping,
   a decoder's memory beyond it (ChoreoNet's GRU, against the non-recurrent model's view
   of the last few steps) has nothing more to learn from these dances.

4. **What the training dances leave reachable.** For each fold, the share of the held-out
   dances' 1..4-grams of steps that occur in some training dance of their type, the
   BLEU-4 ceiling that follows for a model recombining seen sequences
   (:func:`~choreo.baselines.cau.metrics.seen_ngram_ceiling`), and an oracle that picks,
   for each held-out dance, the one training dance of its type (cut to the expert's
   number of steps) that scores best against it: the best that retrieving a whole
   annotated dance could do.

``python benchmarks/music_signal.py --dataset DS`` prints all four; ``results_cau.py`` adds them to RESULTS.md.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from choreo.baselines.cau.data import (  # noqa: E402
    EOD,
    FEATURE_FPS,
    Dance,
    TrackMusic,
    build_vocabulary,
    fold_assignment,
    load_corpus,
)
from choreo.baselines.cau.generate import Bounds, generate  # noqa: E402
from choreo.baselines.cau.metrics import bleu_scores, seen_ngram_ceiling, without_waits  # noqa: E402
from choreo.baselines.cau.ngram import NgramConfig, NgramModel  # noqa: E402
from choreo.dataset.store import Dataset  # noqa: E402

PENALTIES = (1e-3, 1e-2, 1e-1)
WINDOW_BEATS = 8


def beat_features(music: TrackMusic) -> np.ndarray:
    """(n_beats, 16) frame features averaged over each grid beat, normalised per track (mean 0, std 1 per channel)."""
    f, fr = music.features, np.clip((music.grid_s * FEATURE_FPS).astype(int), 0, music.features.shape[1] - 1)
    ends = np.r_[fr[1:], f.shape[1]]
    per = np.stack([f[:, a : max(b, a + 1)].mean(axis=1) for a, b in zip(fr, ends)])
    return (per - per.mean(axis=0)) / (per.std(axis=0) + 1e-6)


def step_features(d: Dance, i: int, beat: int, music: TrackMusic, per: np.ndarray, with_music: bool) -> np.ndarray:
    n = len(d.caus)
    x = [
        1.0,
        i / n,
        (i / n) ** 2,
        float(i == 0),
        float(i == n - 1),
    ]  # where in the dance: known in this setting, not music
    if with_music:
        b = min(beat, len(per) - 1)
        bar = np.zeros(4)
        bar[min(music.bar_position(beat), 3)] = 1.0
        before, after = per[max(0, b - 4) : max(1, b)].mean(axis=0)[:12], per[b : b + 4].mean(axis=0)[:12]
        change = 1.0 - before @ after / (np.linalg.norm(before) * np.linalg.norm(after) + 1e-9)
        x += list(bar) + list(per[b, 12:16]) + [change]
    return np.asarray(x, np.float32)


class MusicReranker:
    """logits = the n-gram's log-probabilities + x_t @ W; W fitted by L-BFGS on the cross-entropy of the expert's
    steps."""

    def __init__(self, vocab, music: dict[str, TrackMusic], with_music: bool, penalty: float):
        self.vocab, self.music, self.with_music, self.penalty = vocab, music, with_music, penalty
        self.per = {t: beat_features(m) for t, m in music.items()}
        self.eod = vocab.index[EOD]

    def _allowed(self, dance_type: str) -> np.ndarray:
        a = self.vocab.allowed(dance_type).copy()
        a[self.eod] = False  # the expert's number of steps: no early end
        return a

    def _rows(self, dances: list[Dance], lm: NgramModel):
        X, P, Y = [], [], []
        for d in dances:
            hist, b = [], int(d.start_beat)
            for i, c in enumerate(d.caus):
                P.append(lm.logp(d.dance_type, hist, self._allowed(d.dance_type)))
                X.append(step_features(d, i, b, self.music[d.track_id], self.per[d.track_id], self.with_music))
                Y.append(self.vocab.index[c])
                hist.append(c)
                b += d.n_beats[i]
        return X, P, Y

    def fit(self, train: list[Dance]) -> "MusicReranker":
        with_music = sorted((d for d in train if d.has_music), key=lambda d: d.track_id)
        inner = {d.track_id: j % 5 for j, d in enumerate(with_music)}
        X, P, Y = [], [], []
        for j in range(5):  # cross-fitted n-gram scores: each dance scored by an n-gram that never saw it
            lm = NgramModel(NgramConfig(), self.vocab.tokens).fit(
                [d for d in train if not (d.has_music and inner[d.track_id] == j)]
            )
            x, p, y = self._rows([d for d in with_music if inner[d.track_id] == j], lm)
            X += x
            P += p
            Y += y
        Xt = torch.from_numpy(np.array(X))  # (N, F)
        Pt = torch.from_numpy(np.maximum(np.array(P), -50.0).astype(np.float32))  # (N, V)
        Yt = torch.from_numpy(np.array(Y))  # (N,)
        W = torch.zeros(Xt.shape[1], Pt.shape[1], requires_grad=True)  # (F, V)
        opt = torch.optim.LBFGS([W], max_iter=300, line_search_fn="strong_wolfe")

        def closure():
            opt.zero_grad()
            loss = torch.nn.functional.cross_entropy(Pt + Xt @ W, Yt) + self.penalty * (W**2).sum()
            loss.backward()
            return loss

        opt.step(closure)
        self.W = W.detach().numpy()
        self.lm = NgramModel(NgramConfig(), self.vocab.tokens).fit(train)
        return self

    def generate(self, d: Dance) -> list[str]:
        allowed, out, b = self._allowed(d.dance_type), [], int(d.start_beat)
        for i in range(len(d.caus)):
            z = (
                self.lm.logp(d.dance_type, out, allowed)
                + step_features(d, i, b, self.music[d.track_id], self.per[d.track_id], self.with_music) @ self.W
            )
            z[~allowed] = -np.inf
            t = self.vocab.tokens[int(np.argmax(z))]
            out.append(t)
            b += max(1, self.vocab.beats[t])
        return out


def steps_bleu4(lm: NgramModel, vocab, music: dict[str, TrackMusic], test: list[Dance]) -> float:
    """Corpus BLEU-4, steps only, of the n-gram's greedy dances with each expert's start and number of steps."""
    hyps = [
        generate(
            lm, vocab, music[d.track_id], d.dance_type, bounds=Bounds(start_beat=d.start_beat, n_steps=len(d.caus))
        ).tokens
        for d in test
    ]
    return bleu_scores([without_waits(h) for h in hyps], [without_waits(list(d.caus)) for d in test])[0][4]


def reranker_table(ds: Dataset, n_folds: int = 5, seed: int = 0) -> list[str]:
    torch.set_num_threads(1)
    vocab = build_vocabulary(ds)
    dances, music, _ = load_corpus(ds, vocab, include=())
    folds = fold_assignment({d.track_id: d.dance_type for d in dances if d.has_music}, n_folds, seed)
    scores: dict[str, list[float]] = {}
    for k in range(n_folds):
        test = [d for d in dances if d.has_music and folds[d.track_id] == k]
        train = [d for d in dances if not (d.has_music and folds[d.track_id] == k)]
        refs = [without_waits(list(d.caus)) for d in test]
        floor = NgramModel(NgramConfig(), vocab.tokens).fit(train)
        scores.setdefault("floor (the n-gram alone)", []).append(steps_bleu4(floor, vocab, music, test))
        for with_music in (False, True):
            for pen in PENALTIES:
                r = MusicReranker(vocab, music, with_music, pen).fit(train)
                name = f"+ {'position and music' if with_music else 'position only'}, penalty {pen:g}"
                scores.setdefault(name, []).append(
                    bleu_scores([without_waits(r.generate(d)) for d in test], refs)[0][4]
                )
    lines = ["| reranker | BLEU-4 steps only, mean ± std over folds | per fold |", "|---|---|---|"]
    lines += [
        f"| {n} | {np.mean(s):.3f} ± {np.std(s):.3f} | {' / '.join(f'{x:.3f}' for x in s)} |" for n, s in scores.items()
    ]
    return lines


CONTEXT_ORDERS = (2, 3, 4, 5, 6)


def context_table(ds: Dataset, n_folds: int = 5, seed: int = 0) -> list[str]:
    """BLEU-4 steps only of the type n-gram at each order in ``CONTEXT_ORDERS``: the floor's protocol (trained on
    every dance outside the fold's held-out tracks, the expert's start and number of steps, greedy)."""
    vocab = build_vocabulary(ds)
    dances, music, _ = load_corpus(ds, vocab, include=())
    folds = fold_assignment({d.track_id: d.dance_type for d in dances if d.has_music}, n_folds, seed)
    lines = [
        "| n-gram order (previous steps seen) | BLEU-4 steps only, mean ± std over folds | per fold |",
        "|---|---|---|",
    ]
    for order in CONTEXT_ORDERS:
        per = []
        for k in range(n_folds):
            test = [d for d in dances if d.has_music and folds[d.track_id] == k]
            lm = NgramModel(NgramConfig(order=order), vocab.tokens).fit(
                [d for d in dances if not (d.has_music and folds[d.track_id] == k)]
            )
            per.append(steps_bleu4(lm, vocab, music, test))
        tag = " (the floor)" if order == NgramConfig().order else ""
        lines.append(
            f"| {order} ({order - 1}){tag} | {np.mean(per):.3f} ± {np.std(per):.3f} | "
            f"{' / '.join(f'{x:.3f}' for x in per)} |"
        )
    return lines


def ceiling_figures(ds: Dataset, n_folds: int = 5, seed: int = 0) -> dict:
    """Per fold: the floor, the retrieval oracle, the seen-n-gram ceiling and the shares behind it; per dance type,
    the shares over all folds. Training side as the floor's: every dance outside the fold's held-out tracks."""
    from sacrebleu.metrics import BLEU

    vocab = build_vocabulary(ds)
    dances, music, _ = load_corpus(ds, vocab, include=())
    folds = fold_assignment({d.track_id: d.dance_type for d in dances if d.has_music}, n_folds, seed)
    sentence = BLEU(tokenize="none", smooth_method="exp", effective_order=True)
    out: dict = {"folds": [], "types": {}}
    counts: dict[str, dict[int, list[float]]] = {}  # type -> n -> [seen n-grams, n-grams]
    for k in range(n_folds):
        test = [d for d in dances if d.has_music and folds[d.track_id] == k]
        train = [d for d in dances if not (d.has_music and folds[d.track_id] == k)]
        refs = [without_waits(list(d.caus)) for d in test]
        seen = [without_waits(list(e.caus)) for e in train]
        picks = []
        for d, r in zip(test, refs):
            cut = [s[: len(r)] for e, s in zip(train, seen) if e.dance_type == d.dance_type]
            picks.append(max(cut, key=lambda h: sentence.sentence_score(" ".join(h), [" ".join(r)]).score))
        fold_counts = {n: [0.0, 0] for n in range(1, 5)}
        for dt in sorted({d.dance_type for d in test}):
            # a held-out Waltz can only reuse Waltz figures: each type against its own training dances
            r_dt = [r for d, r in zip(test, refs) if d.dance_type == dt]
            share, _ = seen_ngram_ceiling(r_dt, [s for e, s in zip(train, seen) if e.dance_type == dt])
            for n in fold_counts:
                m = sum(max(0, len(r) - n + 1) for r in r_dt)
                if not m:  # dances shorter than n steps have no n-grams (and their share is nan)
                    continue
                for c in (fold_counts[n], counts.setdefault(dt, {j: [0.0, 0] for j in range(1, 5)})[n]):
                    c[0] += share[n] * m
                    c[1] += m
        share = {n: a / b if b else float("nan") for n, (a, b) in fold_counts.items()}
        lm = NgramModel(NgramConfig(), vocab.tokens).fit(train)
        out["folds"].append(
            {
                "dances": len(test),
                "floor": steps_bleu4(lm, vocab, music, test),
                "oracle": bleu_scores(picks, refs)[0][4],
                "ceiling": float(np.exp(np.mean(np.log(list(share.values()))))),
                "shares": share,
            }
        )
    for dt, c in sorted(counts.items()):
        out["types"][dt] = {
            "dances": sum(1 for d in dances if d.has_music and d.dance_type == dt),
            "shares": {n: a / b for n, (a, b) in c.items() if b},
        }
    for key in ("floor", "oracle", "ceiling"):
        xs = [f[key] for f in out["folds"]]
        out[key] = (float(np.mean(xs)), float(np.std(xs)))
    return out


def ceiling_table(fig: dict) -> list[str]:
    lines = [
        "| fold | held-out dances | floor (n-gram, greedy) | oracle: best single training dance | ceiling: seen "
        "n-grams only | 1- / 2- / 3- / 4-grams of the held-out dances seen in training |",
        "|---|---|---|---|---|---|",
    ]
    for k, f in enumerate(fig["folds"]):
        lines.append(
            f"| {k} | {f['dances']} | {f['floor']:.3f} | {f['oracle']:.3f} | {f['ceiling']:.3f} | "
            + " / ".join(f"{x:.2f}" for x in f["shares"].values())
            + " |"
        )
    lines.append(
        f"| mean ± std | {sum(f['dances'] for f in fig['folds'])} | "
        + " | ".join(f"{fig[c][0]:.3f} ± {fig[c][1]:.3f}" for c in ("floor", "oracle", "ceiling"))
        + " | |"
    )
    lines += [
        "",
        "| type | held-out dances (all folds) | 1- / 2- / 3- / 4-grams seen in the other folds' dances of the type |",
        "|---|---|---|",
    ]
    for dt, t in fig["types"].items():
        lines.append(f"| {dt} | {t['dances']} | " + " / ".join(f"{x:.2f}" for x in t["shares"].values()) + " |")
    return lines


def repetition_table(ds: Dataset) -> list[str]:
    vocab = build_vocabulary(ds)
    dances, music, _ = load_corpus(ds, vocab, include=())
    rows: dict[str, list[tuple[float, bool, bool]]] = {}
    for d in dances:
        if not d.has_music:
            continue
        per = beat_features(music[d.track_id])
        beats = d.step_beats()[:-1]
        vec = []
        for b in beats:
            w = per[min(int(b), len(per) - 1) : min(int(b) + WINDOW_BEATS, len(per))]
            vec.append((w if len(w) else per[-1:]).mean(axis=0))
        for i in range(1, len(d.caus)):
            sims = [vec[i] @ vec[j] / (np.linalg.norm(vec[i]) * np.linalg.norm(vec[j]) + 1e-9) for j in range(i)]
            j = int(np.argmax(sims))
            rows.setdefault(d.dance_type, []).append((sims[j], d.caus[i] == d.caus[j], d.caus[i] in d.caus[:i]))
    lines = [
        "| type | steps | same CAU as the most similar earlier music, by similarity quartile (low → high) | CAU "
        "danced earlier in the dance at all |",
        "|---|---|---|---|",
    ]
    for dt, r in sorted(rows.items()):
        a = np.array(r, dtype=float)
        q = np.quantile(a[:, 0], [0.25, 0.5, 0.75])
        bins = np.digitize(a[:, 0], q)
        hits = " / ".join(f"{a[bins == k, 1].mean():.2f}" if (bins == k).any() else "-" for k in range(4))
        lines.append(f"| {dt} | {len(a)} | {hits} | {a[:, 2].mean():.2f} |")
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument(
        "--dataset", required=True, help="a dataset with features (e.g. the release after 'choreo features')"
    )
    a = ap.parse_args()
    ds = Dataset.open(a.dataset)
    print("\n".join(reranker_table(ds)))
    print()
    print("\n".join(repetition_table(ds)))
    print()
    print("\n".join(context_table(ds)))
    print()
    print("\n".join(ceiling_table(ceiling_figures(ds))))


if __name__ == "__main__":
    main()
