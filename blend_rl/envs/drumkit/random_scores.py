"""Random training scores (:func:`random_score`): phrases or one sustained pattern on a tempo grid, with optional
off-grid onsets, every gap playable."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from blend_rl.envs.drumkit.notes import GAP_TOLERANCE_S, Note, Score, ScoreError, _as_time, _as_velocity

__all__ = ["random_score"]


def random_score(
    rng: np.random.Generator,
    *,
    duration_s: float,
    bpm_range: tuple[float, float] = (60.0, 140.0),
    min_gap_s: float = 0.25,
    pads: Sequence[str] = ("snare", "tom"),
    velocity_range: tuple[int, int] = (40, 127),
    grid: Sequence[int] = (1, 2, 3, 4),
    off_grid_prob: float = 0.15,
    sustain_prob: float = 0.0,
    name: str | None = None,
) -> Score:
    """A random training score with onsets in ``[0, duration_s)``, all gaps >= ``min_gap_s``.

    One tempo is drawn uniformly from ``bpm_range``. The score is a sequence of short phrases (1, 2 or 4
    beats) and occasional rests; each phrase picks

    * a subdivision from ``grid`` (slots per beat: 1 quarters, 2 eighths, 3 triplets, 4 sixteenths) among
      those whose slot length is >= ``min_gap_s`` at this tempo (if none is, notes fall every k beats),
    * a density (fraction of slots played),
    * a sticking: a one-drum run, an alternation, doubles (two on each pad) or random pads,
    * an accent scheme: none, accents on the beat, or random accents, over a base velocity,

    and each onset is moved off the grid (by up to half a slot) with probability ``off_grid_prob``, so the
    policy sees both metrical and free timing. With probability ``sustain_prob`` the score is instead one pattern
    held from start to end without rests (every slot played, one subdivision, one accent scheme, and a sticking of
    groups of 1-4 notes per pad: alternations, doubles, one-drum runs), the long, dense figures that phrases of
    1-4 beats rarely produce. Onsets that would land closer than ``min_gap_s`` to the
    previous one are dropped, which is what guarantees the gap. Draws only from ``rng``, so a seed fixes
    the score. The default ``name`` records the tempo (``"random_<bpm>bpm"``).
    """
    duration = _as_time(duration_s, "duration_s")
    min_gap = _as_time(min_gap_s, "min_gap_s")
    lo_bpm, hi_bpm = (float(b) for b in bpm_range)
    if not 0 < lo_bpm <= hi_bpm < math.inf:
        raise ScoreError(f"bpm_range must be 0 < low <= high, got {bpm_range!r}")
    pads = tuple(pads)
    if not pads or not all(isinstance(p, str) and p for p in pads):
        raise ScoreError(f"pads must be a non-empty list of pad names, got {pads!r}")
    v_lo, v_hi = (_as_velocity(v) for v in velocity_range)
    if v_lo > v_hi:
        raise ScoreError(f"velocity_range must be low <= high, got {velocity_range!r}")
    subs = tuple(int(s) for s in grid)
    if not subs or any(s < 1 for s in subs):
        raise ScoreError(f"grid must be positive subdivisions per beat, got {grid!r}")
    if not 0.0 <= off_grid_prob <= 1.0:
        raise ScoreError(f"off_grid_prob must be in [0, 1], got {off_grid_prob!r}")
    if not 0.0 <= sustain_prob <= 1.0:
        raise ScoreError(f"sustain_prob must be in [0, 1], got {sustain_prob!r}")
    if duration <= 0.0:
        raise ScoreError(f"duration_s must be > 0, got {duration_s!r}")

    bpm = float(rng.uniform(lo_bpm, hi_bpm)) if hi_bpm > lo_bpm else lo_bpm
    beat_s = 60.0 / bpm
    feasible = sorted(s for s in subs if beat_s / s >= min_gap - GAP_TOLERANCE_S)
    v_mid = (v_lo + v_hi) // 2
    kinds = ("run", "alternate", "doubles", "random") if len(pads) > 1 else ("run",)

    # Drawn only when enabled, so that sustain_prob=0 keeps every seed's score as it was.
    sustained = sustain_prob > 0.0 and rng.random() < sustain_prob
    held: tuple | None = None  # a sustained score's phrase parameters, drawn once
    notes: list[Note] = []
    prev: float | None = None  # last accepted onset
    beat_pos = 0.0  # start of the current phrase, in beats
    total_beats = duration / beat_s
    played = 0
    while beat_pos < total_beats:
        # Rests give the policy silence to wait through (and only after something was played, so scores
        # do not routinely open with long silences).
        if not sustained and notes and rng.random() < 0.2:
            beat_pos += float(rng.integers(1, 3))
            continue
        phrase_beats = int(rng.choice((1, 2, 4)))
        if held is not None:
            sub, step_beats, density, kind, group, first, second, accent, base = held
            phrase_beats = max(phrase_beats, int(math.ceil(step_beats)))
        else:
            if feasible:
                sub = int(rng.choice(feasible))
                step_beats = 1.0 / sub
            else:
                # Even quarters are too fast: play every k-th beat, the slowest grid that keeps the gap.
                sub = 1
                k = math.ceil((min_gap - GAP_TOLERANCE_S) / beat_s)
                step_beats = float(k)
                phrase_beats = max(phrase_beats, k)
            density = float(rng.uniform(0.5, 1.0))
            kind = kinds[int(rng.integers(len(kinds)))]
            first = int(rng.integers(len(pads)))
            second = (first + int(rng.integers(1, len(pads)))) % len(pads) if len(pads) > 1 else first
            accent = ("none", "downbeat", "random")[int(rng.integers(3))]
            # With accents, keep the unaccented base in the lower half so the accents stand out.
            base = int(rng.integers(v_lo, (v_mid if accent != "none" else v_hi) + 1))
            group = {"alternate": 1, "doubles": 2}.get(kind, 1)  # notes per pad before the sticking switches
            if sustained:
                density = 1.0
                kind, group = ("groups", int(rng.integers(1, 5))) if len(pads) > 1 else ("run", 1)
                held = (sub, step_beats, density, kind, group, first, second, accent, base)
            else:
                played = 0
        n_slots = max(1, round(phrase_beats / step_beats))
        for j in range(n_slots):
            if rng.random() > density:
                continue
            t = (beat_pos + j * step_beats) * beat_s
            if rng.random() < off_grid_prob:
                t += float(rng.uniform(-0.5, 0.5)) * step_beats * beat_s
            if t < 0.0 or t >= duration:
                continue
            if prev is not None and t - prev < min_gap:
                if t - prev < min_gap - 1e-9:
                    continue  # genuinely too close (an off-grid shove): drop it
                # Only float rounding on a slot exactly min_gap long: nudge it so the gap holds exactly.
                t = prev + min_gap
                while t - prev < min_gap:
                    t = float(np.nextafter(t, math.inf))
                if t >= duration:
                    continue
            if kind == "run":
                pad = pads[first]
            elif kind in ("alternate", "doubles", "groups"):  # `group` notes on one pad, then on the other
                pad = (pads[first], pads[second])[(played // group) % 2]
            else:
                pad = pads[int(rng.integers(len(pads)))]
            on_beat = sub == 1 or j % sub == 0
            if (accent == "downbeat" and on_beat) or (accent == "random" and rng.random() < 0.3):
                vel = int(rng.integers(max(base, v_mid), v_hi + 1))
            else:
                vel = base + int(rng.integers(-6, 7))  # a little human unevenness
            notes.append(Note(t, pad, min(max(vel, v_lo), v_hi)))
            prev = t
            played += 1
        beat_pos += n_slots * step_beats

    if not notes:
        # Very short durations or unlucky densities: an empty score is useless for training.
        notes.append(Note(0.0, pads[int(rng.integers(len(pads)))], int(rng.integers(v_lo, v_hi + 1))))
    return Score(tuple(notes), name=name if name is not None else f"random_{bpm:.1f}bpm")
