"""Corpus BLEU-1..4 of generated CAU sequences, with sacrebleu.

Settings: ``tokenize="none"`` (CAU names such as ``C-1-3`` stay whole tokens;
sacrebleu's default tokenizer would split them), BLEU-n as sacrebleu's BLEU with
``max_ngram_order=n`` (geometric mean of 1..n-gram precisions, brevity penalty),
``smooth_method="exp"`` (sacrebleu's default), one reference per dance, tokens
joined by spaces, SOD/EOD left out, NIL waits kept. Scores are on 0..1.
"""

from __future__ import annotations

from sacrebleu.metrics import BLEU


def bleu_scores(hypotheses: list[list[str]], references: list[list[str]], max_order: int = 4) -> tuple[dict[int, float], str]:
    """({n: corpus BLEU-n on 0..1}, sacrebleu signature of BLEU-4)."""
    if len(hypotheses) != len(references):
        raise ValueError(f"{len(hypotheses)} hypotheses but {len(references)} references; they must pair up")
    if not hypotheses:
        raise ValueError("no sequences to score")
    hyp = [" ".join(h) for h in hypotheses]
    ref = [[" ".join(r) for r in references]]
    out, sig = {}, ""
    for n in range(1, max_order + 1):
        metric = BLEU(tokenize="none", max_ngram_order=n, smooth_method="exp")
        out[n] = metric.corpus_score(hyp, ref).score / 100.0
        sig = str(metric.get_signature())
    return out, sig
