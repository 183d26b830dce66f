"""Tests for blend_rl.envs.drumkit.score: MIDI/inline reading, validation, random scores, count-in."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import mido
import numpy as np
import pytest

from blend_rl.envs.drumkit.score import (
    DEFAULT_NOTE_MAP,
    Note,
    Score,
    ScoreError,
    load_score,
    random_score,
    read_midi,
    score_from_inline,
    to_score_time,
    validate_score,
    with_count_in,
)

# The example scores live in the repository (data/scores/make_example_scores.py writes them).
SCORES_DIR = Path(__file__).resolve().parents[1] / "data" / "scores"
KIT = ("snare", "tom")
TPB = 480


@pytest.fixture(scope="module")
def scores_dir() -> Path:
    if not SCORES_DIR.is_dir():
        pytest.fail(f"example scores directory missing: {SCORES_DIR} (run python data/scores/make_example_scores.py)")
    return SCORES_DIR


def _write_midi(
    path: Path, tracks: list[list[tuple[int, mido.Message | mido.MetaMessage]]], file_type: int = 1
) -> Path:
    """Save tracks given as (absolute tick, message) events; MIDI stores delta ticks, so encode them here."""
    mid = mido.MidiFile(type=file_type, ticks_per_beat=TPB)
    for events in tracks:
        track, now = mido.MidiTrack(), 0
        for tick, msg in sorted(events, key=lambda e: e[0]):  # stable: same-tick events keep their order
            track.append(msg.copy(time=tick - now))
            now = tick
        mid.tracks.append(track)
    mid.save(path)
    return path


def _hits(beats: list[float], note: int = 38, channel: int = 9, velocity: int = 100) -> list[tuple[int, mido.Message]]:
    """note_on/note_off pairs at the given beats (absolute ticks)."""
    events = []
    for b in beats:
        t = round(b * TPB)
        events.append((t, mido.Message("note_on", channel=channel, note=note, velocity=velocity)))
        events.append((t + 30, mido.Message("note_off", channel=channel, note=note, velocity=0)))
    return events


def _tempo(beat: float, bpm: float) -> tuple[int, mido.MetaMessage]:
    return round(beat * TPB), mido.MetaMessage("set_tempo", tempo=round(60e6 / bpm))


# ------------------------------------------------------------------------------------ example files


def test_alternate_quarters_example(scores_dir: Path) -> None:
    score = load_score(scores_dir / "alternate_quarters_100bpm.mid", kit_pads=KIT)
    beat_s = 60.0 / 100
    assert score.name == "alternate_quarters_100bpm"
    assert len(score) == 8
    assert score.pads == ("snare", "tom")
    assert [n.pad for n in score] == ["snare", "tom"] * 4
    assert [n.velocity for n in score] == [90] * 8
    np.testing.assert_allclose(score.times, [i * beat_s for i in range(8)], atol=1e-6)
    assert score.duration_s == pytest.approx(7 * beat_s, abs=1e-6)


def test_snare_fill_example(scores_dir: Path) -> None:
    score = load_score(scores_dir / "snare_fill_90bpm.mid", kit_pads=KIT)
    beat_s = 60.0 / 90  # the file stores 666667 us/beat, hence the 1e-5 tolerance below
    beats = [0, 1, 2, 3, 3.5, 4, 5, 6, 7, 7.5]
    pads = ["snare"] * 4 + ["tom"] + ["snare"] * 4 + ["tom"]
    assert len(score) == 10
    assert score.pads == ("snare", "tom")
    assert [n.pad for n in score] == pads
    assert [n.velocity for n in score] == [80 if p == "tom" else 100 for p in pads]
    np.testing.assert_allclose(score.times, [b * beat_s for b in beats], atol=1e-5)


# ------------------------------------------------------------------------------------------ MIDI


def test_tempo_change_type1_tempo_in_other_track(tmp_path: Path) -> None:
    # Tempo map in track 0 (120 bpm, then 60 bpm from beat 2); a further change to 240 bpm sits in the
    # drum track itself at beat 4, to check tempo messages are merged across tracks.
    tempo_track = [_tempo(0, 120), _tempo(2, 60)]
    drums = _hits([0, 1, 2, 3, 5, 6]) + [_tempo(4, 240)]
    score = read_midi(_write_midi(tmp_path / "tempo.mid", [tempo_track, drums]))
    # beats 0,1 at 0.5 s/beat; beats 2,3 at 1 s/beat; beat 4 reached at 3.0 s; then 0.25 s/beat.
    np.testing.assert_allclose(score.times, [0.0, 0.5, 1.0, 2.0, 3.25, 3.5], atol=1e-9)


def test_tempo_change_type0_and_leading_rest(tmp_path: Path) -> None:
    # First note on beat 2: score time 0 is the file's first beat, so the first onset is one beat in.
    # The change to 150 bpm at beat 2 comes after a note at the same tick, in the file order.
    events = [_tempo(0, 100)] + _hits([1, 2]) + [_tempo(2, 150)] + _hits([3], note=47)
    score = read_midi(_write_midi(tmp_path / "type0.mid", [events], file_type=0))
    np.testing.assert_allclose(score.times, [0.6, 1.2, 1.6], atol=1e-9)
    assert [n.pad for n in score] == ["snare", "snare", "tom"]


def test_other_channels_and_velocity_zero_ignored(tmp_path: Path) -> None:
    events = _hits([0, 1], velocity=70)
    events += _hits([2], channel=0)  # a melodic channel: ignored
    events.append((3 * TPB, mido.Message("note_on", channel=9, note=38, velocity=0)))  # a note-off in disguise
    events += _hits([4], note=45, velocity=127)
    score = read_midi(_write_midi(tmp_path / "mixed.mid", [events]))
    assert [(n.pad, n.velocity) for n in score] == [("snare", 70), ("snare", 70), ("tom", 127)]
    np.testing.assert_allclose(score.times, [0.0, 0.5, 2.0], atol=1e-9)  # MIDI's default 120 bpm


def test_unknown_notes_listed_and_dropped(tmp_path: Path) -> None:
    events = _hits([0], note=36) + _hits([1], note=38) + _hits([2], note=42) + _hits([3], note=41)
    path = _write_midi(tmp_path / "unknown.mid", [events])
    with pytest.raises(ScoreError) as err:
        load_score(path, kit_pads=KIT)
    msg = str(err.value)
    assert "MIDI note 36 at 0.000 s" in msg and "MIDI note 42 at 1.000 s" in msg
    assert "MIDI note 38" not in msg and "MIDI note 41" not in msg  # mapped notes are not listed
    assert "drop_unknown=true" in msg and str(path) in msg
    score = load_score(path, kit_pads=KIT, drop_unknown=True)
    assert [(n.time_s, n.pad) for n in score] == [(0.5, "snare"), (1.5, "tom")]


def test_custom_note_map_and_pad_not_on_kit(tmp_path: Path) -> None:
    path = _write_midi(tmp_path / "kick.mid", [_hits([0], note=36) + _hits([1], note=38)])
    note_map = {**DEFAULT_NOTE_MAP, "kick": [36]}
    with pytest.raises(ScoreError, match=r"pad 'kick' at 0\.000 s"):
        load_score(path, note_map=note_map, kit_pads=KIT)
    # {note: pad} form is accepted too, and kit_pads defaults to the note map's pads.
    score = load_score(path, note_map={36: "kick", 38: "snare"})
    assert [n.pad for n in score] == ["kick", "snare"]
    with pytest.raises(ScoreError, match="mapped to both"):
        load_score(path, note_map={"snare": [38], "tom": [38]})


def test_too_close_onsets_named(tmp_path: Path) -> None:
    # 120 bpm sixteenths are 125 ms apart: too fast for a 250 ms minimum.
    path = _write_midi(tmp_path / "fast.mid", [_hits([0, 0.25, 1])])
    with pytest.raises(ScoreError) as err:
        load_score(path, kit_pads=KIT, min_gap_s=0.25)
    msg = str(err.value)
    assert "0.000 s -> 0.125 s (125.0 ms" in msg
    assert "250 ms" in msg and str(path) in msg
    assert "0.125 s -> 0.500 s" not in msg  # 375 ms is fine
    assert len(load_score(path, kit_pads=KIT, min_gap_s=0.1)) == 3


def test_exact_min_gap_with_tick_rounding_is_accepted() -> None:
    # Eighths at 120 bpm are exactly 0.25 s; rounding must not turn that into a violation.
    score = score_from_inline({"bpm": 120, "beats": [[b / 2, "snare", 90] for b in range(8)]})
    assert len(validate_score(score, kit_pads=KIT, min_gap_s=0.25)) == 8


def test_empty_scores(tmp_path: Path) -> None:
    path = _write_midi(tmp_path / "melody_only.mid", [_hits([0, 1], channel=2)])
    with pytest.raises(ScoreError, match="empty") as err:
        load_score(path, kit_pads=KIT)
    assert str(path) in str(err.value)
    with pytest.raises(ScoreError, match="empty"):
        load_score([], kit_pads=KIT)
    only_unknown = _write_midi(tmp_path / "hats.mid", [_hits([0], note=42)])
    with pytest.raises(ScoreError, match="empty.*after dropping 1"):
        load_score(only_unknown, kit_pads=KIT, drop_unknown=True)


def test_not_midi_and_missing(tmp_path: Path) -> None:
    bogus = tmp_path / "notes.mid"
    bogus.write_text("this is not a MIDI file\n")
    with pytest.raises(ScoreError, match="not a readable MIDI file") as err:
        load_score(bogus, kit_pads=KIT)
    assert str(bogus) in str(err.value)
    truncated = tmp_path / "truncated.mid"
    truncated.write_bytes(b"MThd\x00\x00\x00\x06\x00\x01\x00\x01\x01\xe0MTrk\x00\x00\x01\x00\x00\x99")
    with pytest.raises(ScoreError, match="truncated.mid"):
        load_score(truncated, kit_pads=KIT)
    missing = tmp_path / "nope.mid"
    with pytest.raises(ScoreError, match="not found") as err:
        load_score(str(missing), kit_pads=KIT)
    assert str(missing) in str(err.value)


# ---------------------------------------------------------------------------------------- inline


def test_inline_forms_agree() -> None:
    lists = load_score([[0.0, "snare", 100], [0.6, "tom", 90], [1.2, "snare"]], kit_pads=KIT)
    dicts = load_score(
        [
            {"time_s": 1.2, "pad": "snare"},
            {"time_s": 0.0, "pad": "snare", "velocity": 100},
            {"time": 0.6, "pad": "tom", "velocity": 90.0},
        ],
        kit_pads=KIT,
    )
    compact = load_score({"bpm": 100, "beats": [[0, "snare", 100], [1, "tom", 90], [2, "snare"]]}, kit_pads=KIT)
    expected = [(0.0, "snare", 100), (0.6, "tom", 90), (1.2, "snare", 100)]
    for score in (lists, dicts, compact):
        assert [(pytest.approx(n.time_s), n.pad, n.velocity) for n in score] == expected
    assert lists.notes == dicts.notes  # unsorted input is sorted by time


def test_compact_form_dict_beats_and_name() -> None:
    score = load_score(
        {"name": "fill", "bpm": 60, "beats": [{"beat": 1.5, "pad": "tom", "velocity": 70}]}, kit_pads=KIT
    )
    assert score.name == "fill" and score.notes == (Note(1.5, "tom", 70),)


@pytest.mark.parametrize(
    ("spec", "match"),
    [
        ([[0.0, "snare", 200]], "velocity"),
        ([[0.0, "snare", 90.5]], "velocity"),
        ([[-1.0, "snare", 90]], ">= 0"),
        ([["x", "snare", 90]], "number"),
        ([[0.0, "", 90]], "pad"),
        ([{"pad": "snare"}], "time_s"),
        ([0.5], "note #0"),
        ({"bpm": 0, "beats": []}, "bpm"),
        ({"tempo": 100}, "notes"),
        (42, "cannot read"),
    ],
)
def test_inline_errors(spec: object, match: str) -> None:
    with pytest.raises(ScoreError, match=match):
        load_score(spec, kit_pads=KIT)


def test_json_round_trip(tmp_path: Path) -> None:
    score = Score((Note(0.5, "tom", 64), Note(0.0, "snare", 127)), name="rt")
    assert score.times == (0.0, 0.5)
    back = Score.from_dict(json.loads(json.dumps(score.to_dict())))
    assert back == score
    path = tmp_path / "rt.json"
    path.write_text(json.dumps(score.to_dict()))
    assert load_score(path, kit_pads=KIT) == score
    path.write_text("{not json")
    with pytest.raises(ScoreError, match="rt.json"):
        load_score(path, kit_pads=KIT)


# ---------------------------------------------------------------------------------------- random


def test_random_scores_respect_constraints() -> None:
    for seed in range(150):
        rng = np.random.default_rng(seed)
        min_gap = (0.15, 0.25, 0.4)[seed % 3]
        score = random_score(rng, duration_s=10.0, min_gap_s=min_gap, velocity_range=(50, 120))
        times = np.array(score.times)
        assert len(score) >= 1
        assert np.all(np.diff(times) >= min_gap), (seed, np.diff(times).min())
        assert times.min() >= 0.0 and times.max() < 10.0
        assert set(score.pads) <= set(KIT)
        assert all(50 <= n.velocity <= 120 for n in score)
        validate_score(score, kit_pads=KIT, min_gap_s=min_gap)
        bpm = float(score.name.removeprefix("random_").removesuffix("bpm"))
        assert 60.0 <= bpm <= 140.0


def test_random_score_tempo_and_grid() -> None:
    # Fixed 90 bpm, eighths only, no off-grid: every onset sits on a multiple of 1/3 s.
    for seed in range(30):
        score = random_score(
            np.random.default_rng(seed), duration_s=8.0, bpm_range=(90, 90), grid=(2,), off_grid_prob=0.0
        )
        slots = np.array(score.times) / (60.0 / 90 / 2)
        np.testing.assert_allclose(slots, np.round(slots), atol=1e-6)
    # Narrow bpm range with quarters only: all gaps are whole beats of a tempo in range.
    score = random_score(np.random.default_rng(3), duration_s=20.0, bpm_range=(100, 101), grid=(1,), off_grid_prob=0.0)
    assert np.diff(score.times).min() >= 60.0 / 101 - 1e-9
    # A min gap longer than a beat falls back to every k-th beat.
    slow = random_score(np.random.default_rng(4), duration_s=20.0, bpm_range=(120, 120), min_gap_s=1.0)
    assert np.diff(slow.times).min() >= 1.0


def test_random_score_variety_and_single_pad() -> None:
    on_grid_only, off_grid_seen, runs, alternations, accents = True, False, 0, 0, 0
    for seed in range(40):
        score = random_score(np.random.default_rng(seed), duration_s=12.0, bpm_range=(120, 120), grid=(1, 2))
        pads = [n.pad for n in score]
        runs += sum(a == b for a, b in itertools.pairwise(pads))
        alternations += sum(a != b for a, b in itertools.pairwise(pads))
        vels = [n.velocity for n in score]
        accents += max(vels) - min(vels) >= 30
        slots = np.array(score.times) / 0.25
        off = np.abs(slots - np.round(slots)) > 1e-6
        off_grid_seen |= bool(off.any())
        on_grid_only &= bool(off.mean() < 0.5)
    assert off_grid_seen and on_grid_only and runs > 0 and alternations > 0 and accents > 10
    solo = random_score(np.random.default_rng(0), duration_s=5.0, pads=("snare",))
    assert solo.pads == ("snare",)


def test_sustained_random_scores_hold_one_dense_pattern() -> None:
    """sustain_prob=1: no rests, every slot of one subdivision played, a sticking of groups of 1-4 per pad; the
    gap limit still holds; sustain_prob=0 leaves every seed's score unchanged (it draws nothing extra)."""
    groups_seen = set()
    for seed in range(40):
        score = random_score(np.random.default_rng(seed), duration_s=8.0, sustain_prob=1.0, off_grid_prob=0.0)
        gaps = np.diff(score.times)
        assert gaps.min() >= 0.25 - 1e-9
        np.testing.assert_allclose(gaps, gaps[0], atol=1e-6)  # one subdivision, no rests, nothing dropped
        assert score.times[-1] + gaps[0] >= 8.0 - 1e-6  # held to the end
        pads = [n.pad for n in score]
        changes = [i for i, (a, b) in enumerate(itertools.pairwise(pads), 1) if a != b]
        if changes:  # equal group lengths between pad changes
            lengths = np.diff([0, *changes])
            assert len(set(lengths.tolist())) == 1, (seed, pads)
            groups_seen.add(int(lengths[0]))
    assert groups_seen == {1, 2, 3, 4}
    # pinned from the generator before sustain_prob existed: the training and validation streams are unchanged
    old = random_score(np.random.default_rng(0), duration_s=8.0, sustain_prob=0.0)
    assert len(old) == 16
    assert [(round(n.time_s, 4), n.pad, n.velocity) for n in old.notes[:3]] == [
        (1.0815, "tom", 112),
        (1.3519, "tom", 105),
        (1.8926, "snare", 111),
    ]
    with pytest.raises(ScoreError, match="sustain_prob"):
        random_score(np.random.default_rng(0), duration_s=5.0, sustain_prob=2.0)


def test_random_score_deterministic_per_seed() -> None:
    kw = {"duration_s": 15.0, "off_grid_prob": 0.3}
    a = random_score(np.random.default_rng(123), **kw)
    b = random_score(np.random.default_rng(123), **kw)
    c = random_score(np.random.default_rng(124), **kw)
    assert a == b and a != c


def test_random_score_argument_errors() -> None:
    rng = np.random.default_rng(0)
    for kw in (
        {"bpm_range": (140, 60)},
        {"pads": ()},
        {"velocity_range": (0, 127)},
        {"grid": (0,)},
        {"off_grid_prob": 1.5},
        {"duration_s": 0.0},
    ):
        with pytest.raises(ScoreError):
            random_score(rng, **{"duration_s": 5.0, **kw})


# -------------------------------------------------------------------------------------- count-in


def test_count_in_shift() -> None:
    score = Score((Note(0.0, "snare", 90), Note(0.6, "tom", 80)), name="x")
    perf = with_count_in(score)
    assert perf.times == (1.0, 1.6) and perf.name == "x" and [n.pad for n in perf] == ["snare", "tom"]
    assert with_count_in(score, 2.5).times == (2.5, pytest.approx(3.1))
    assert with_count_in(score, 0.0) == score
    assert [to_score_time(t, 2.5) for t in with_count_in(score, 2.5).times] == pytest.approx(list(score.times))
    assert to_score_time(0.25) == pytest.approx(-0.75)  # during the count-in
    with pytest.raises(ScoreError):
        with_count_in(score, -1.0)
