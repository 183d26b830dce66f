"""Drum scores for the robot drummer: notes, MIDI/inline loading, validation, random generation.

A score is a time-sorted list of :class:`Note` (onset time in seconds, pad name, MIDI velocity).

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
import math
import os
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mido
import numpy as np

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

#: General MIDI percussion notes mapped onto the kit's pads (pad name -> MIDI note numbers).
#: snare <- side stick (37), acoustic snare (38), electric snare (40);
#: tom <- all six GM toms (41, 43, 45, 47, 48, 50), since the kit has a single tom.
DEFAULT_NOTE_MAP: dict[str, tuple[int, ...]] = {
    "snare": (37, 38, 40),
    "tom": (41, 43, 45, 47, 48, 50),
}

#: The pads of the default kit.
DEFAULT_KIT_PADS: tuple[str, ...] = ("snare", "tom")

#: Channel 10 in MIDI's 1-based numbering is the General MIDI drum channel; mido numbers channels from 0.
DRUM_CHANNEL: int = 9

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

# Longest list of offending notes/pairs printed in one error: enough to see the pattern, short enough
# to keep a log readable when a whole file is wrong.
_MAX_LISTED = 20


class ScoreError(ValueError):
    """A score could not be read, or is not playable on the kit (the message says what and where)."""


def unmapped_pad(midi_note: int) -> str:
    """Pad name given to a MIDI note that the note map does not cover, e.g. ``"midi:36"``."""
    return f"{UNMAPPED_PAD_PREFIX}{int(midi_note)}"


def _describe_pad(pad: str) -> str:
    # Errors should speak the user's language: MIDI note numbers for unmapped file notes, pad names else.
    if pad.startswith(UNMAPPED_PAD_PREFIX):
        return f"MIDI note {pad[len(UNMAPPED_PAD_PREFIX) :]}"
    return f"pad {pad!r}"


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


# --------------------------------------------------------------------------------------------- MIDI


def _note_lookup(note_map: Mapping[Any, Any] | None) -> dict[int, str]:
    """MIDI note -> pad from either ``{pad: [notes]}`` (the documented form) or ``{note: pad}``."""
    if note_map is None:
        note_map = DEFAULT_NOTE_MAP
    lookup: dict[int, str] = {}

    def add(midi_note: Any, pad: Any) -> None:
        if isinstance(midi_note, bool) or not isinstance(midi_note, (int, np.integer)):
            # YAML keys may arrive as strings ("38"); accept plain digit strings only.
            if isinstance(midi_note, str) and midi_note.strip().isdigit():
                midi_note = int(midi_note)
            else:
                raise ScoreError(f"note_map: MIDI note must be an integer 0-127, got {midi_note!r}")
        midi_note = int(midi_note)
        if not 0 <= midi_note <= 127:
            raise ScoreError(f"note_map: MIDI note must be 0-127, got {midi_note}")
        if not isinstance(pad, str) or not pad:
            raise ScoreError(f"note_map: pad must be a non-empty string, got {pad!r}")
        if lookup.get(midi_note, pad) != pad:
            # One note feeding two pads would make the score depend on dict order: refuse.
            raise ScoreError(f"note_map: MIDI note {midi_note} is mapped to both {lookup[midi_note]!r} and {pad!r}")
        lookup[midi_note] = pad

    for key, value in note_map.items():
        if isinstance(key, str) and not key.strip().isdigit():
            notes = [value] if isinstance(value, (int, np.integer)) else list(value)
            for midi_note in notes:
                add(midi_note, key)
        else:
            add(key, value)
    return lookup


def read_midi(
    path: str | os.PathLike[str],
    *,
    note_map: Mapping[Any, Any] | None = None,
    name: str | None = None,
) -> Score:
    """Read the drum part of a standard MIDI file (type 0 or 1) as an *unvalidated* score.

    * Only channel 10 (mido channel 9, the General MIDI drum channel) is read; notes on other channels are
      ignored, since they are melodic parts, not drums.
    * A ``note_on`` with velocity > 0 is an onset, its velocity kept. ``note_on`` with velocity 0 is a
      note-off by MIDI convention and is ignored, as are ``note_off`` messages (drums have no duration).
    * ``set_tempo`` meta messages are honoured wherever they are: tracks are merged (type 1 files
      usually keep the tempo map in track 0 and notes elsewhere), and each onset's time is the time at the
      last tempo change plus ``mido.tick2second`` of the ticks since it. Working from absolute ticks, not
      summed per-message float deltas, keeps long files free of accumulated rounding.
    * Time 0 is tick 0 of the file (the first beat), not the first note.
    * MIDI notes not in ``note_map`` get the pad ``"midi:<note>"`` so :func:`validate_score` can report
      them (or drop them with ``drop_unknown``).

    ``note_map`` is ``{pad: [midi notes]}`` (``{midi note: pad}`` is also accepted); default
    :data:`DEFAULT_NOTE_MAP`. ``name`` defaults to the file's stem. Raises :class:`ScoreError` for a missing
    file or one that mido cannot parse, naming the path.
    """
    p = Path(path)
    lookup = _note_lookup(note_map)
    if not p.exists():
        raise ScoreError(f"score file not found: {p}")
    if not p.is_file():
        raise ScoreError(f"score path is not a file: {p}")
    try:
        mid = mido.MidiFile(p)
    except Exception as exc:
        # mido signals a bad file with whatever the parser tripped on (OSError "MThd not found", EOFError,
        # KeyError, ValueError, ...); turn them all into one error type that names the file and what was seen.
        if isinstance(exc, EOFError):
            why = f"file ends early (truncated?) after {p.stat().st_size} bytes"
        else:
            why = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
        raise ScoreError(f"{p} is not a readable MIDI file: {why}") from exc
    if mid.type == 2:
        # Type 2 tracks are independent sequences with their own tempo: there is no single timeline.
        raise ScoreError(f"{p}: type 2 (asynchronous) MIDI files are not supported; use type 0 or 1")
    tpb = mid.ticks_per_beat
    if not isinstance(tpb, int) or tpb <= 0:
        raise ScoreError(f"{p}: unsupported time division (ticks_per_beat={tpb!r})")

    tempo = 500_000  # MIDI default: 120 bpm until the first set_tempo
    seg_tick, seg_s = 0, 0.0  # absolute tick / seconds where the current tempo took effect
    tick = 0
    notes: list[Note] = []
    elsewhere: dict[int, int] = {}  # notes on other channels (mido numbering), to say what the file holds
    for msg in mido.merge_tracks(mid.tracks):
        tick += msg.time  # merged tracks keep delta times in ticks
        if msg.type == "set_tempo":
            seg_s += mido.tick2second(tick - seg_tick, tpb, tempo)
            seg_tick, tempo = tick, msg.tempo
        elif msg.type == "note_on" and msg.channel == DRUM_CHANNEL and msg.velocity > 0:
            t = seg_s + mido.tick2second(tick - seg_tick, tpb, tempo)
            pad = lookup.get(msg.note, unmapped_pad(msg.note))
            notes.append(Note(t, pad, msg.velocity))
        elif msg.type == "note_on" and msg.velocity > 0:
            elsewhere[msg.channel] = elsewhere.get(msg.channel, 0) + 1
    score_name = p.stem if name is None else name
    if not notes:
        seen = ", ".join(f"{n} note{'s' * (n != 1)} on channel {c + 1}" for c, n in sorted(elsewhere.items()))
        seen = seen or "no notes on any channel"
        raise ScoreError(
            f"score {score_name!r} ({p}) is empty: no notes on channel 10 ({seen}; drums are read from channel 10)"
        )
    return Score(tuple(notes), name=score_name)


# ------------------------------------------------------------------------------------------- inline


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


# --------------------------------------------------------------------------------------- validation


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


# ------------------------------------------------------------------------------------------- random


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
