"""Drum score types: :class:`Note`, :class:`Score`, :class:`ScoreError`, the inline forms a config writes, and the
two clocks (score time, performance time).

Time convention
---------------
*Score time* 0 is the score's first beat: for a MIDI file that is tick 0 of the file, **not** the first
note. A file whose first note falls on beat 2 therefore has its first onset at one beat's duration.
Keeping rests at the start of a file matters because the musical phrasing (what is on the beat and what
is off it) is defined relative to the bar, not relative to whichever note happens to come first.

A *performance* may start with a count-in (a lead time before score time 0 so the robot can get into
position); :func:`with_count_in` shifts a score onto performance time. Hit times reported back (by the
environment, by metrics, in logs) are always in **score time**: subtract the count-in with
:func:`to_score_time` before reporting, so numbers are comparable across runs with different count-ins
and can be matched directly against the notes of the un-shifted score.

Inline forms (:func:`score_from_inline`): ``[[time_s, pad, velocity], ...]``, a list of ``{"time_s", "pad",
"velocity"}`` dicts, ``{"name": ..., "notes": [...]}`` (the :meth:`Score.to_dict` form) or the compact
``{"bpm": 100, "beats": [[beat, pad, velocity], ...]}``.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = [
    "DEFAULT_KIT_PADS",
    "DEFAULT_VELOCITY",
    "GAP_TOLERANCE_S",
    "UNMAPPED_PAD_PREFIX",
    "Note",
    "Score",
    "ScoreError",
    "score_from_inline",
    "to_score_time",
    "unmapped_pad",
    "with_count_in",
]

#: The pads of the default kit.
DEFAULT_KIT_PADS: tuple[str, ...] = ("snare", "tom")

#: Velocity given to inline notes that leave it out (a firm mezzo-forte hit).
DEFAULT_VELOCITY: int = 100

#: Slack allowed when comparing onset gaps with the playable minimum. Tick-to-second conversion with a
#: tempo in whole microseconds (90 bpm is stored as 666667 us/beat) makes an "exactly 0.25 s" gap come out
#: a hair short; 1 us is far below anything a robot arm can resolve, so it only absorbs rounding.
GAP_TOLERANCE_S: float = 1e-6

#: Pad names of MIDI notes that ``note_map`` does not map are ``"midi:<note>"``. Keeping them in the score
#: (rather than dropping them while reading) lets :func:`validate_score` list the offending MIDI notes,
#: and lets the caller decide with ``drop_unknown`` whether that is an error.
UNMAPPED_PAD_PREFIX: str = "midi:"


class ScoreError(ValueError):
    """A score could not be read, or is not playable on the kit (the message says what and where)."""


def unmapped_pad(midi_note: int) -> str:
    """Pad name given to a MIDI note that the note map does not cover, e.g. ``"midi:36"``."""
    return f"{UNMAPPED_PAD_PREFIX}{int(midi_note)}"


@dataclass(frozen=True)
class Note:
    """One drum hit: onset ``time_s`` (seconds of score time, >= 0), ``pad`` name, MIDI ``velocity`` 1-127.

    Values are checked and normalised to plain ``float``/``str``/``int`` on construction, so notes built
    from numpy scalars or YAML floats compare and serialise like any other.
    """

    time_s: float
    pad: str
    velocity: int

    def __post_init__(self) -> None:
        t = _as_time(self.time_s, "time_s")
        if not isinstance(self.pad, str) or not self.pad:
            raise ScoreError(f"note pad must be a non-empty string, got {self.pad!r}")
        v = _as_velocity(self.velocity)
        # Frozen dataclass: normalising needs object.__setattr__.
        object.__setattr__(self, "time_s", t)
        object.__setattr__(self, "velocity", v)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready ``{"time_s", "pad", "velocity"}``."""
        return {"time_s": self.time_s, "pad": self.pad, "velocity": self.velocity}


def _as_time(value: Any, what: str) -> float:
    if isinstance(value, bool):  # bool is an int; True as a time is surely a config mistake
        raise ScoreError(f"{what} must be a number of seconds, got {value!r}")
    try:
        t = float(value)
    except (TypeError, ValueError):
        raise ScoreError(f"{what} must be a number of seconds, got {value!r}") from None
    if not math.isfinite(t) or t < 0.0:
        raise ScoreError(f"{what} must be finite and >= 0, got {value!r}")
    return t


def _as_velocity(value: Any) -> int:
    if isinstance(value, bool):
        raise ScoreError(f"velocity must be an integer 1-127, got {value!r}")
    try:
        f = float(value)
    except (TypeError, ValueError):
        raise ScoreError(f"velocity must be an integer 1-127, got {value!r}") from None
    # YAML/JSON may hand over 90.0; accept integral floats but not 90.5 (silently rounding hides typos).
    if not f.is_integer() or not 1 <= f <= 127:
        raise ScoreError(f"velocity must be an integer 1-127, got {value!r}")
    return int(f)


@dataclass(frozen=True)
class Score:
    """An immutable drum score: ``notes`` sorted by onset time, plus a ``name`` for messages and logs.

    Any iterable of :class:`Note` may be passed; it is stored as a tuple sorted by ``time_s`` (stable, so
    simultaneous notes keep their given order).
    """

    notes: tuple[Note, ...] = ()
    name: str = "score"

    def __post_init__(self) -> None:
        notes = tuple(self.notes)
        for i, n in enumerate(notes):
            if not isinstance(n, Note):
                raise ScoreError(f"score {self.name!r}: notes[{i}] is not a Note: {n!r}")
        # Sorting here means every consumer (validation, the env's note pointer) can rely on order.
        object.__setattr__(self, "notes", tuple(sorted(notes, key=lambda n: n.time_s)))
        object.__setattr__(self, "name", str(self.name))

    def __len__(self) -> int:
        """Number of notes."""
        return len(self.notes)

    def __iter__(self) -> Iterator[Note]:
        """Iterate over the notes in time order."""
        return iter(self.notes)

    @property
    def duration_s(self) -> float:
        """Score time of the last onset (0.0 for an empty score); trailing rests are not counted."""
        return self.notes[-1].time_s if self.notes else 0.0

    @property
    def pads(self) -> tuple[str, ...]:
        """Distinct pads used, sorted by name (sorted so the result is deterministic)."""
        return tuple(sorted({n.pad for n in self.notes}))

    @property
    def times(self) -> tuple[float, ...]:
        """Onset times in seconds, in order."""
        return tuple(n.time_s for n in self.notes)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready ``{"name": ..., "notes": [{"time_s", "pad", "velocity"}, ...]}``."""
        return {"name": self.name, "notes": [n.to_dict() for n in self.notes]}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Score:
        """Inverse of :meth:`to_dict`; notes may also be ``[time_s, pad, velocity]`` lists."""
        if not isinstance(data, Mapping) or "notes" not in data:
            raise ScoreError(f"score dict must have a 'notes' list, got {data!r}")
        name = str(data.get("name", "score"))
        return cls(tuple(_parse_notes(data["notes"], name)), name=name)


def with_count_in(score: Score, count_in_s: float = 1.0) -> Score:
    """The score shifted ``count_in_s`` seconds later, i.e. on performance time.

    Use it to schedule a performance; hit times reported back are always in score time (see
    :func:`to_score_time`), never in this shifted time.
    """
    c = _as_time(count_in_s, "count_in_s")
    return Score(tuple(Note(n.time_s + c, n.pad, n.velocity) for n in score.notes), name=score.name)


def to_score_time(performance_time_s: float, count_in_s: float = 1.0) -> float:
    """Convert a performance time (count-in included) to score time; negative during the count-in."""
    return float(performance_time_s) - _as_time(count_in_s, "count_in_s")


def _parse_note(item: Any, index: int, where: str) -> Note:
    try:
        if isinstance(item, Note):
            return item
        if isinstance(item, Mapping):
            if "time_s" in item:
                t = item["time_s"]
            elif "time" in item:
                t = item["time"]
            else:
                raise ScoreError("missing 'time_s'")
            if "pad" not in item:
                raise ScoreError("missing 'pad'")
            return Note(t, item["pad"], item.get("velocity", DEFAULT_VELOCITY))
        if isinstance(item, Sequence) and not isinstance(item, (str, bytes)) and len(item) in (2, 3):
            vel = item[2] if len(item) == 3 else DEFAULT_VELOCITY
            return Note(item[0], item[1], vel)
        raise ScoreError("expected [time_s, pad, velocity] or {time_s, pad, velocity}")
    except ScoreError as exc:
        raise ScoreError(f"{where}: note #{index} {item!r}: {exc}") from None


def _parse_notes(items: Any, name: str) -> list[Note]:
    if not isinstance(items, Sequence) or isinstance(items, (str, bytes)):
        raise ScoreError(f"score {name!r}: notes must be a list, got {items!r}")
    return [_parse_note(item, i, f"score {name!r}") for i, item in enumerate(items)]


def _parse_compact(spec: Mapping[str, Any], name: str) -> Score:
    bpm = spec.get("bpm")
    if isinstance(bpm, bool) or not isinstance(bpm, (int, float, np.number)) or not 0 < float(bpm) < math.inf:
        raise ScoreError(f"score {name!r}: compact form needs a positive 'bpm', got {bpm!r}")
    beat_s = 60.0 / float(bpm)
    beats = spec["beats"]
    if not isinstance(beats, Sequence) or isinstance(beats, (str, bytes)):
        raise ScoreError(f"score {name!r}: 'beats' must be a list, got {beats!r}")
    notes = []
    for i, item in enumerate(beats):
        # Rewrite each [beat, pad, velocity] as a timed note and reuse the timed-note parser (and its errors).
        if isinstance(item, Mapping):
            if "beat" not in item:
                raise ScoreError(f"score {name!r}: beat #{i} {item!r}: missing 'beat'")
            beat, rest = item["beat"], {k: v for k, v in item.items() if k != "beat"}
            timed: Any = {**rest, "time_s": _as_time(beat, f"beat #{i}") * beat_s}
        elif isinstance(item, Sequence) and not isinstance(item, (str, bytes)) and len(item) in (2, 3):
            timed = [_as_time(item[0], f"score {name!r}: beat #{i}") * beat_s, *list(item)[1:]]
        else:
            raise ScoreError(f"score {name!r}: beat #{i} {item!r}: expected [beat, pad, velocity]")
        notes.append(_parse_note(timed, i, f"score {name!r} (beat form)"))
    return Score(tuple(notes), name=name)


def score_from_inline(spec: Any, *, name: str | None = None) -> Score:
    """Build an *unvalidated* score from an inline config value.

    Accepted forms (lists/dicts, or any ``Sequence``/``Mapping`` such as OmegaConf containers):

    * ``[[time_s, pad, velocity], ...]`` or ``[{"time_s": .., "pad": .., "velocity": ..}, ...]``;
      ``velocity`` may be left out (:data:`DEFAULT_VELOCITY`), ``"time"`` is accepted for ``"time_s"``.
    * ``{"name": .., "notes": [...]}`` (the :meth:`Score.to_dict` form).
    * ``{"bpm": 100, "beats": [[beat, pad, velocity], ...]}``: ``beat`` counts beats elapsed since score
      time 0, so ``0`` is the first beat, ``1`` the second, ``1.5`` the "and" of the second; onset time is
      ``beat * 60 / bpm``. Items may also be ``{"beat", "pad", "velocity"}`` dicts.
    * A :class:`Score` is returned unchanged (renamed if ``name`` is given).
    """
    if isinstance(spec, Score):
        return spec if name is None else Score(spec.notes, name=name)
    if isinstance(spec, Mapping):
        nm = name if name is not None else str(spec.get("name", "inline"))
        if "beats" in spec:
            return _parse_compact(spec, nm)
        if "notes" in spec:
            return Score(tuple(_parse_notes(spec["notes"], nm)), name=nm)
        raise ScoreError(f"inline score dict needs 'notes' or 'bpm'+'beats', got keys {sorted(map(str, spec))}")
    if isinstance(spec, Sequence) and not isinstance(spec, (str, bytes)):
        nm = "inline" if name is None else name
        return Score(tuple(_parse_notes(spec, nm)), name=nm)
    raise ScoreError(f"cannot read a score from {type(spec).__name__} {spec!r}")
