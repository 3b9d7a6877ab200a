"""Tables of the evaluation protocol (:mod:`choreo.baselines.cau.protocol`) as Markdown."""

from __future__ import annotations

from choreo.baselines.cau.protocol import MODES, Crossval

KEYS = ("bleu4_steps", "bleu4_waits", "start_error_beats", "length_ratio", "nonempty_share", "type_share")


def _ms(res: Crossval, variant: str, mode: str, key: str) -> str:
    m, s = res.summary(variant, mode, key)
    return f"{m:.3f} ± {s:.3f}"


def crossval_table(res: Crossval, variants: list[str], modes=MODES) -> str:
    """One row per model and mode: BLEU-1..4 both forms and the choreographer metrics, mean ± std over folds."""
    lines = [
        "| model | bounds | BLEU-1 / 2 / 3 / 4 steps only | BLEU-1 / 2 / 3 / 4 with waits | start error [beats] | "
        "length ratio | dances with a CAU | CAUs of the type |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for v in variants:
        for mode in modes:
            if not any(r.variant == v and r.mode == mode for r in res.results):
                continue
            steps = (
                " / ".join(f"{res.summary(v, mode, f'bleu{n}_steps')[0]:.3f}" for n in range(1, 4))
                + " / "
                + _ms(res, v, mode, "bleu4_steps")
            )
            waits = (
                " / ".join(f"{res.summary(v, mode, f'bleu{n}_waits')[0]:.3f}" for n in range(1, 4))
                + " / "
                + _ms(res, v, mode, "bleu4_waits")
            )
            lines.append(
                f"| {v} | {mode} | {steps} | {waits} | " + " | ".join(_ms(res, v, mode, k) for k in KEYS[2:]) + " |"
            )
    return "\n".join(lines)


def per_type_table(res: Crossval, variants: list[str], mode: str, key: str = "bleu4_steps") -> str:
    """BLEU-4 (or ``key``) per dance type, the held-out dances of all folds pooled."""
    types = sorted({dt for v in variants for dt in res.per_type.get(v, {}).get(mode, {})})
    lines = ["| model | " + " | ".join(types) + " |", "|---|" + "---|" * len(types)]
    for v in variants:
        pt = res.per_type.get(v, {}).get(mode, {})
        lines.append(
            f"| {v} | "
            + " | ".join(f"{pt[dt][key]:.3f} ({int(pt[dt]['n_dances'])})" if dt in pt else "-" for dt in types)
            + " |"
        )
    return "\n".join(lines)
