"""Write the held-out drum test scores (standard MIDI, drums on channel 10, GM 38 = snare, 47 = tom).

    python data/drum/make_test_scores.py        # -> data/drum/test_scores/*.mid

Hand-written, never drawn by the training or validation generators: off-grid timing, one-drum runs, alternating
triplets, accents, slow and fast tempi, each <= 20 s with onset gaps >= 250 ms on the two pads. bench/drum_policy.py
plays them with a learned policy and with the trajectory optimiser.
"""

from pathlib import Path

import mido

OUT = Path(__file__).resolve().parent / "test_scores"
SNARE, TOM = 38, 47
TPB = 480


def write(name: str, bpm: float, notes: list[tuple[float, int, int]]) -> None:
    """``notes``: (beat, GM note, velocity)."""
    mid = mido.MidiFile(ticks_per_beat=TPB)
    track = mido.MidiTrack()
    mid.tracks.append(track)
    track.append(mido.MetaMessage("set_tempo", tempo=mido.bpm2tempo(bpm), time=0))
    events = []
    for beat, note, vel in notes:
        t = int(round(beat * TPB))
        events += [
            (t, 1, mido.Message("note_on", channel=9, note=note, velocity=vel)),
            (t + TPB // 8, 0, mido.Message("note_off", channel=9, note=note, velocity=0)),
        ]
    now = 0
    for t, _, msg in sorted(events, key=lambda e: (e[0], e[1])):
        track.append(msg.copy(time=t - now))
        now = t
    OUT.mkdir(parents=True, exist_ok=True)
    mid.save(OUT / f"{name}.mid")


def main() -> None:
    # off-grid: a 96 bpm groove whose onsets are pushed and pulled by 20-70 ms
    pushes = [0.0, 0.05, -0.08, 0.1, 0.0, -0.04, 0.09, -0.1, 0.03, 0.0, 0.07, -0.06]
    write("off_grid_96bpm", 96, [(i * 0.75 + d, SNARE if i % 3 else TOM, 90) for i, d in enumerate(pushes)])
    # one-drum runs: four snare eighths at 120 bpm (250 ms apart), then four tom eighths, twice
    write(
        "one_drum_runs_120bpm",
        120,
        [(bar * 4 + i * 0.5, SNARE if (i // 4) % 2 == 0 else TOM, 96) for bar in range(2) for i in range(8)],
    )
    # alternating triplets at 80 bpm (250 ms apart), snare / tom
    write("alternating_triplets_80bpm", 80, [(i / 3, SNARE if i % 2 == 0 else TOM, 88) for i in range(24)])
    # accents: eighths at 90 bpm (333 ms), accent on every beat, soft in between
    write("accents_90bpm", 90, [(i * 0.5, SNARE if i % 4 < 2 else TOM, 120 if i % 2 == 0 else 50) for i in range(24)])
    # slow and sparse, with rests: 60 bpm quarters and halves
    write(
        "sparse_60bpm",
        60,
        [
            (0, SNARE, 100),
            (1, TOM, 80),
            (3, SNARE, 110),
            (4, SNARE, 70),
            (6, TOM, 100),
            (7, SNARE, 90),
            (9, TOM, 120),
            (10, TOM, 60),
        ],
    )
    # fast: 140 bpm quarters and eighths (eighths 214 ms would be too close; quarters 429 ms) alternating
    write("quarters_140bpm", 140, [(i, SNARE if i % 2 == 0 else TOM, 80 + (i % 3) * 15) for i in range(20)])


if __name__ == "__main__":
    main()
