"""Scoring a drum performance against its score: onset F1 on the right pad, timing and velocity errors.

Everything is in score time (the clock of the notes). A hit *matches* a note when it is on the note's pad and
within ``+-window_s`` (50 ms by default) of its onset.

Matching and combination over pads
----------------------------------
Matching is done **per pad** with :func:`mir_eval.util.match_events` (the maximum one-to-one matching that
:func:`mir_eval.onset.f_measure` itself uses), between the pad's note onsets and the hits on that pad. The
per-pad figures are :func:`mir_eval.onset.f_measure` of those two lists. The **combined** figures sum the true
positives over pads: ``precision = TP / (all hits)``, ``recall = TP / (all notes)``, ``f1 = 2PR / (P + R)``. So a
hit on the wrong pad is a false positive *and* its note a false negative, exactly as in the per-pad scores.

Error counts (``n_hits = tp + wrong_pad + extra`` and ``n_notes = tp + missed``)
-----------------------------------------------------------------------------------
* ``missed``: notes without a matching hit on their pad (including the notes played on the wrong pad).
* ``wrong_pad``: unmatched hits within ``+-window_s`` of a missed note on *another* pad (each missed note
  explains at most one such hit; nearest pairs first).
* ``extra``: every other unmatched hit (double strokes, hits in rests, hits during the count-in).

Timing (matched notes only, milliseconds): ``timing_signed_mean_ms`` (hit minus onset: > 0 is late) and the
mean, median and 95th percentile (linear interpolation) of the absolute error. ``velocity_error``: mean
``|note velocity - hit velocity|`` over matched notes (MIDI units). Figures over an empty set are ``None``.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Iterable, Sequence
from typing import Any

import mir_eval
import numpy as np

from blend_rl.envs.drumkit.hits import Hit
from blend_rl.envs.drumkit.score import Score

__all__ = ["DEFAULT_WINDOW_S", "EVAL_KEYS", "evaluate_performance", "match_notes", "summary_line"]

DEFAULT_WINDOW_S = 0.05

#: Top-level keys of :func:`evaluate_performance`'s result (= ``eval.json``).
EVAL_KEYS: tuple[str, ...] = (
    "score",
    "n_notes",
    "n_hits",
    "window_ms",
    "f1",
    "precision",
    "recall",
    "tp",
    "combination",
    "timing_mean_abs_ms",
    "timing_median_abs_ms",
    "timing_p95_abs_ms",
    "timing_max_abs_ms",
    "timing_signed_mean_ms",
    "velocity_error",
    "wrong_pad",
    "extra",
    "missed",
    "per_pad",
    "notes",
)

_COMBINATION = (
    "per pad: mir_eval.onset.f_measure / mir_eval.util.match_events between the pad's notes and the hits on "
    "that pad; combined: TP summed over pads, precision = TP / all hits, recall = TP / all notes"
)


def _quiet_f_measure(ref: np.ndarray, est: np.ndarray, window: float) -> tuple[float, float, float]:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # mir_eval warns on empty lists (the score is then 0, which we want)
        return mir_eval.onset.f_measure(ref, est, window=window)


def match_notes(score: Score, hits: Sequence[Hit], window_s: float = DEFAULT_WINDOW_S) -> dict[int, int]:
    """``{note index: hit index}`` of the per-pad maximum matching within ``+-window_s`` (see module docs)."""
    notes = score.notes
    pairs: dict[int, int] = {}
    for pad in sorted({n.pad for n in notes}):
        n_idx = [i for i, n in enumerate(notes) if n.pad == pad]
        h_idx = sorted((i for i, h in enumerate(hits) if h.pad == pad), key=lambda i: hits[i].time_s)
        if not n_idx or not h_idx:
            continue
        ref = np.array([notes[i].time_s for i in n_idx], dtype=np.float64)
        est = np.array([hits[i].time_s for i in h_idx], dtype=np.float64)
        for r, e in mir_eval.util.match_events(ref, est, float(window_s)):
            pairs[n_idx[r]] = h_idx[e]
    return dict(sorted(pairs.items()))


def _stat(values: np.ndarray, fn) -> float | None:
    return float(fn(values)) if values.size else None


def evaluate_performance(
    score: Score,
    hits: Iterable[Hit],
    *,
    window_s: float = DEFAULT_WINDOW_S,
    pads: Sequence[str] | None = None,
) -> dict[str, Any]:
    """Score ``hits`` (score time) against ``score``; returns the ``eval.json`` dict (keys :data:`EVAL_KEYS`).

    ``pads`` orders ``per_pad`` (default: sorted pads of the notes and hits; pads listed but unused are
    left out).
    """
    if not window_s > 0:
        raise ValueError(f"window_s must be > 0 seconds, got {window_s!r}")
    hits = sorted(hits, key=lambda h: h.time_s)
    notes = score.notes
    pairs = match_notes(score, hits, window_s)
    matched_hits = set(pairs.values())

    used = {n.pad for n in notes} | {h.pad for h in hits}
    order = [p for p in (pads or ()) if p in used] + sorted(used - set(pads or ()))
    per_pad: dict[str, Any] = {}
    for pad in order:
        ref = np.array([n.time_s for n in notes if n.pad == pad], dtype=np.float64)
        est = np.array([h.time_s for h in hits if h.pad == pad], dtype=np.float64)
        f, p, r = _quiet_f_measure(ref, est, float(window_s))
        tp = sum(1 for i in pairs if notes[i].pad == pad)
        per_pad[pad] = {"f1": float(f), "precision": float(p), "recall": float(r), "tp": tp,
                        "n_notes": int(ref.size), "n_hits": int(est.size)}  # fmt: skip

    tp = len(pairs)
    precision = tp / len(hits) if hits else 0.0
    recall = tp / len(notes) if notes else 0.0
    f1 = 2 * precision * recall / (precision + recall) if precision + recall > 0 else 0.0

    # Wrong-pad hits: unmatched hits near a missed note on another pad, nearest pairs first, one-to-one.
    missed_idx = [i for i in range(len(notes)) if i not in pairs]
    free_hits = [j for j in range(len(hits)) if j not in matched_hits]
    candidates = sorted(
        (abs(hits[j].time_s - notes[i].time_s), i, j)
        for i in missed_idx
        for j in free_hits
        if hits[j].pad != notes[i].pad and abs(hits[j].time_s - notes[i].time_s) <= window_s
    )
    wrong_of_note: dict[int, int] = {}
    used_hits: set[int] = set()
    for _, i, j in candidates:
        if i not in wrong_of_note and j not in used_hits:
            wrong_of_note[i] = j
            used_hits.add(j)

    errors = np.array([hits[j].time_s - notes[i].time_s for i, j in pairs.items()], dtype=np.float64) * 1e3
    abs_err = np.abs(errors)
    vel_err = np.array([abs(notes[i].velocity - hits[j].velocity) for i, j in pairs.items()], dtype=np.float64)

    note_rows = []
    for i, n in enumerate(notes):
        row: dict[str, Any] = {"time_s": n.time_s, "pad": n.pad, "velocity": n.velocity}
        if i in pairs:
            h = hits[pairs[i]]
            row.update(status="hit", hit_time_s=h.time_s, error_ms=(h.time_s - n.time_s) * 1e3,
                       hit_velocity=h.velocity)  # fmt: skip
        elif i in wrong_of_note:
            h = hits[wrong_of_note[i]]
            row.update(status="wrong_pad", hit_time_s=h.time_s, hit_pad=h.pad, hit_velocity=h.velocity)
        else:
            row.update(status="missed")
        note_rows.append(row)

    return {
        "score": score.name,
        "n_notes": len(notes),
        "n_hits": len(hits),
        "window_ms": float(window_s) * 1e3,
        "f1": float(f1),
        "precision": float(precision),
        "recall": float(recall),
        "tp": tp,
        "combination": _COMBINATION,
        "timing_mean_abs_ms": _stat(abs_err, np.mean),
        "timing_median_abs_ms": _stat(abs_err, np.median),
        "timing_p95_abs_ms": _stat(abs_err, lambda a: np.percentile(a, 95)),
        "timing_max_abs_ms": _stat(abs_err, np.max),
        "timing_signed_mean_ms": _stat(errors, np.mean),
        "velocity_error": _stat(vel_err, np.mean),
        "wrong_pad": len(wrong_of_note),
        "extra": len(hits) - tp - len(wrong_of_note),
        "missed": len(notes) - tp,
        "per_pad": per_pad,
        "notes": note_rows,
    }


def summary_line(ev: dict[str, Any]) -> str:
    """One line with the headline figures of an :func:`evaluate_performance` result."""

    def ms(v: Any) -> str:
        return "n/a" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.2f}"

    vel = ev.get("velocity_error")
    return (
        f"F1 {ev['f1']:.3f} (P {ev['precision']:.3f}, R {ev['recall']:.3f}); |error| ms mean "
        f"{ms(ev['timing_mean_abs_ms'])}, median {ms(ev['timing_median_abs_ms'])}, p95 {ms(ev['timing_p95_abs_ms'])}; "
        f"signed mean {ms(ev['timing_signed_mean_ms'])} ms; wrong pad {ev['wrong_pad']}, extra {ev['extra']}, "
        f"missed {ev['missed']}; velocity error {'n/a' if vel is None else f'{vel:.1f}'}"
    )
