"""Write the two example drum scores (standard MIDI, drums on channel 10, GM 38 = snare, 47 = tom).

    python data/scores/make_example_scores.py        # -> data/scores/*.mid

The scores the README's drumming commands and the tests play: eight alternating snare / tom quarters at 100 bpm,
and a 90 bpm snare groove with a tom on the "and" of beats 4 and 8. Each note lasts an eighth of a beat; the track
ends one beat after the last note.
"""

from pathlib import Path

import mido

OUT = Path(__file__).resolve().parent
SNARE, TOM = 38, 47
TPB = 480


def write(name: str, bpm: float, notes: list[tuple[float, int, int]]) -> Path:
    """``notes``: (beat, GM note, velocity), in time order. Returns the written file."""
    mid = mido.MidiFile(type=0, ticks_per_beat=TPB)
    track = mido.MidiTrack()
    mid.tracks.append(track)
    track.append(mido.MetaMessage("set_tempo", tempo=mido.bpm2tempo(bpm), time=0))
    now = 0
    for beat, note, vel in notes:
        t = int(round(beat * TPB))
        track.append(mido.Message("note_on", channel=9, note=note, velocity=vel, time=t - now))
        track.append(mido.Message("note_off", channel=9, note=note, velocity=0, time=TPB // 8))
        now = t + TPB // 8
    track.append(mido.MetaMessage("end_of_track", time=TPB))
    path = OUT / f"{name}.mid"
    mid.save(path)
    return path


def main() -> None:
    write("alternate_quarters_100bpm", 100, [(i, SNARE if i % 2 == 0 else TOM, 90) for i in range(8)])
    groove = [(0, SNARE, 100), (1, SNARE, 100), (2, SNARE, 100), (3, SNARE, 100), (3.5, TOM, 80)]
    write("snare_fill_90bpm", 90, groove + [(b + 4, p, v) for b, p, v in groove])


if __name__ == "__main__":
    main()
