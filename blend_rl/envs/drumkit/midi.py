"""Reading drum scores from Standard MIDI files (type 0 and 1, with ``mido``): the General MIDI note map, the drum
channel and :func:`read_midi`."""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import mido
import numpy as np

from blend_rl.envs.drumkit.notes import Note, Score, ScoreError, unmapped_pad

__all__ = ["DEFAULT_NOTE_MAP", "DRUM_CHANNEL", "read_midi"]

#: General MIDI percussion notes mapped onto the kit's pads (pad name -> MIDI note numbers).
#: snare <- side stick (37), acoustic snare (38), electric snare (40);
#: tom <- all six GM toms (41, 43, 45, 47, 48, 50), since the kit has a single tom.
DEFAULT_NOTE_MAP: dict[str, tuple[int, ...]] = {
    "snare": (37, 38, 40),
    "tom": (41, 43, 45, 47, 48, 50),
}

#: Channel 10 in MIDI's 1-based numbering is the General MIDI drum channel; mido numbers channels from 0.
DRUM_CHANNEL: int = 9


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
