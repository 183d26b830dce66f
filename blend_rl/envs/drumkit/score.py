"""Drum scores for the robot drummer: loading any source into a checked score (:func:`load_score`,
:func:`validate_score`); every score name is importable from here.

A score is a time-sorted list of :class:`Note` (onset time in seconds, pad name, MIDI velocity): the types, the
inline forms and the clocks (score time vs performance time) are in :mod:`blend_rl.envs.drumkit.notes`, MIDI
reading in :mod:`blend_rl.envs.drumkit.midi`, the training-score generator in
:mod:`blend_rl.envs.drumkit.random_scores`.

Sources
-------
* Standard MIDI files (type 0 and 1), read with ``mido`` (:func:`read_midi`).
* Inline scores from config (:func:`score_from_inline`): ``[[time_s, pad, velocity], ...]``, a list of
  ``{"time_s", "pad", "velocity"}`` dicts, ``{"name": ..., "notes": [...]}`` (the :meth:`Score.to_dict`
  form) or the compact ``{"bpm": 100, "beats": [[beat, pad, velocity], ...]}``.
* A JSON file holding any of the inline forms.
* :func:`random_score` for training.

:func:`load_score` takes any of these and returns a score checked by :func:`validate_score`.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from blend_rl.envs.drumkit.midi import DEFAULT_NOTE_MAP, DRUM_CHANNEL, _note_lookup, read_midi
from blend_rl.envs.drumkit.notes import (
    DEFAULT_KIT_PADS,
    DEFAULT_VELOCITY,
    GAP_TOLERANCE_S,
    UNMAPPED_PAD_PREFIX,
    Note,
    Score,
    ScoreError,
    _as_time,
    score_from_inline,
    to_score_time,
    unmapped_pad,
    with_count_in,
)
from blend_rl.envs.drumkit.random_scores import random_score

__all__ = [
    "DEFAULT_KIT_PADS",
    "DEFAULT_NOTE_MAP",
    "DEFAULT_VELOCITY",
    "DRUM_CHANNEL",
    "GAP_TOLERANCE_S",
    "UNMAPPED_PAD_PREFIX",
    "Note",
    "Score",
    "ScoreError",
    "load_score",
    "random_score",
    "read_midi",
    "score_from_inline",
    "to_score_time",
    "unmapped_pad",
    "validate_score",
    "with_count_in",
]


# Longest list of offending notes/pairs printed in one error: enough to see the pattern, short enough
# to keep a log readable when a whole file is wrong.
_MAX_LISTED = 20


def _describe_pad(pad: str) -> str:
    # Errors should speak the user's language: MIDI note numbers for unmapped file notes, pad names else.
    if pad.startswith(UNMAPPED_PAD_PREFIX):
        return f"MIDI note {pad[len(UNMAPPED_PAD_PREFIX) :]}"
    return f"pad {pad!r}"


def validate_score(
    score: Score,
    *,
    kit_pads: Iterable[str],
    min_gap_s: float = 0.25,
    drop_unknown: bool = False,
    source: str | None = None,
) -> Score:
    """Check that ``score`` is playable on a kit with ``kit_pads``; return it (minus unknown notes if asked).

    Checks, in order:

    1. Every note's pad is on the kit. Offending notes (unmapped MIDI notes or foreign pad names, with
       their times) are listed in the error, or removed when ``drop_unknown`` is true.
    2. The score is not empty (after dropping).
    3. Consecutive onsets are at least ``min_gap_s`` apart, whatever the pads: the gap is the robot's
       fastest re-strike / pad change, so simultaneous hits (flams, two pads at once) are rejected too.
       Each offending pair is named with its times and gap; :data:`GAP_TOLERANCE_S` absorbs rounding.

    ``source`` (e.g. the file path) is named in errors; it defaults to the score's name. Raises
    :class:`ScoreError`.
    """
    kit = set(kit_pads)
    if not kit:
        raise ScoreError("kit_pads is empty")
    min_gap = _as_time(min_gap_s, "min_gap_s")
    where = f"score {score.name!r}" if source is None else f"score {score.name!r} ({source})"

    unknown = [n for n in score.notes if n.pad not in kit]
    if unknown and not drop_unknown:
        listed = ", ".join(f"{_describe_pad(n.pad)} at {n.time_s:.3f} s" for n in unknown[:_MAX_LISTED])
        more = f", ... and {len(unknown) - _MAX_LISTED} more" if len(unknown) > _MAX_LISTED else ""
        raise ScoreError(
            f"{where}: {len(unknown)} note(s) not on the kit (pads: {', '.join(sorted(kit))}): {listed}{more}. "
            "Map them in note_map, or set drop_unknown=true to drop them."
        )
    if unknown:
        score = Score(tuple(n for n in score.notes if n.pad in kit), name=score.name)

    if not score.notes:
        dropped = f" after dropping {len(unknown)} note(s) not on the kit" if unknown else ""
        raise ScoreError(f"{where} is empty: no notes{dropped}")

    close = [(a, b) for a, b in zip(score.notes, score.notes[1:]) if b.time_s - a.time_s < min_gap - GAP_TOLERANCE_S]
    if close:
        listed = ", ".join(
            f"{a.time_s:.3f} s -> {b.time_s:.3f} s ({(b.time_s - a.time_s) * 1000:.1f} ms, {a.pad} -> {b.pad})"
            for a, b in close[:_MAX_LISTED]
        )
        more = f", ... and {len(close) - _MAX_LISTED} more" if len(close) > _MAX_LISTED else ""
        raise ScoreError(
            f"{where}: {len(close)} onset pair(s) closer than the playable minimum of "
            f"{min_gap * 1000:.0f} ms (min_gap_s={min_gap:g}): {listed}{more}"
        )
    return score


def load_score(
    spec: Any,
    *,
    note_map: Mapping[Any, Any] | None = None,
    kit_pads: Iterable[str] | None = None,
    min_gap_s: float = 0.25,
    drop_unknown: bool = False,
    name: str | None = None,
) -> Score:
    """Load a score from any supported source and return it validated (see :func:`validate_score`).

    ``spec`` may be a path (``str`` or ``PathLike``) to a MIDI file (any suffix other than ``.json`` is
    read as MIDI, so a mislabelled file gives a "not a MIDI file" error naming it) or to a JSON file
    holding an inline form; an inline list/dict (:func:`score_from_inline`); or a :class:`Score`.
    Relative paths are relative to the current working directory. ``note_map`` applies to MIDI files
    (default :data:`DEFAULT_NOTE_MAP`); ``kit_pads`` defaults to the pads named by ``note_map``.
    """
    if kit_pads is None:
        kit_pads = sorted(set(_note_lookup(note_map).values()))
    source: str | None = None
    if isinstance(spec, (str, os.PathLike)):
        path = Path(spec)
        source = str(path)
        if path.suffix.lower() == ".json":
            if not path.is_file():
                raise ScoreError(f"score file not found: {path}")
            try:
                data = json.loads(path.read_text())
            except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
                raise ScoreError(f"{path} is not a readable JSON score: {exc}") from exc
            score = score_from_inline(data, name=name if name is not None else _json_name(data, path))
        else:
            score = read_midi(path, note_map=note_map, name=name)
    else:
        score = score_from_inline(spec, name=name)
    return validate_score(score, kit_pads=kit_pads, min_gap_s=min_gap_s, drop_unknown=drop_unknown, source=source)


def _json_name(data: Any, path: Path) -> str:
    # A JSON dict may carry its own name (to_dict output does); otherwise name the score after the file.
    if isinstance(data, Mapping) and "name" in data:
        return str(data["name"])
    return path.stem
