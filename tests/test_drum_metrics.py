"""Drum performance metrics on hand-made hits: perfect, shifted, wrong pad, extra, missed; per-pad and combined."""

import math

import pytest

from blend_rl.drum.metrics import EVAL_KEYS, evaluate_performance, match_notes, summary_line
from blend_rl.envs.drumkit.hits import Hit
from blend_rl.envs.drumkit.score import Note, Score

SCORE = Score((Note(0.0, "snare", 90), Note(0.6, "tom", 80), Note(1.2, "snare", 100), Note(1.8, "tom", 70)),
              name="four")  # fmt: skip


def perfect_hits(shift=0.0, velocity_offset=0):
    return [Hit(n.time_s + shift, n.pad, n.velocity + velocity_offset) for n in SCORE.notes]


def test_perfect_performance():
    ev = evaluate_performance(SCORE, perfect_hits())
    assert set(EVAL_KEYS) <= set(ev)
    assert ev["f1"] == ev["precision"] == ev["recall"] == 1.0
    assert ev["tp"] == 4 and ev["wrong_pad"] == ev["extra"] == ev["missed"] == 0
    for key in ("timing_mean_abs_ms", "timing_median_abs_ms", "timing_p95_abs_ms", "timing_signed_mean_ms"):
        assert ev[key] == pytest.approx(0.0, abs=1e-9)
    assert ev["velocity_error"] == 0.0
    assert ev["per_pad"]["snare"] == {"f1": 1.0, "precision": 1.0, "recall": 1.0, "tp": 2, "n_notes": 2, "n_hits": 2}
    assert [n["status"] for n in ev["notes"]] == ["hit"] * 4
    assert "F1 1.000" in summary_line(ev)


@pytest.mark.parametrize("shift", [0.010, -0.010])
def test_hits_shifted_by_10_ms(shift):
    ev = evaluate_performance(SCORE, perfect_hits(shift, velocity_offset=-5))
    assert ev["f1"] == 1.0
    assert ev["timing_mean_abs_ms"] == pytest.approx(10.0)
    assert ev["timing_median_abs_ms"] == pytest.approx(10.0)
    assert ev["timing_p95_abs_ms"] == pytest.approx(10.0)
    assert ev["timing_signed_mean_ms"] == pytest.approx(math.copysign(10.0, shift))
    assert ev["velocity_error"] == pytest.approx(5.0)


def test_outside_the_window_is_a_miss_and_an_extra():
    hits = perfect_hits()
    hits[1] = Hit(0.6 + 0.06, "tom", 80)  # 60 ms late: outside +-50 ms
    ev = evaluate_performance(SCORE, hits)
    assert ev["tp"] == 3 and ev["missed"] == 1 and ev["extra"] == 1 and ev["wrong_pad"] == 0
    assert ev["precision"] == pytest.approx(0.75) and ev["recall"] == pytest.approx(0.75)
    assert ev["per_pad"]["tom"]["f1"] == pytest.approx(0.5)


def test_wrong_pad():
    hits = perfect_hits()
    hits[1] = Hit(0.605, "snare", 80)  # the tom note played on the snare
    ev = evaluate_performance(SCORE, hits)
    assert ev["tp"] == 3 and ev["wrong_pad"] == 1 and ev["missed"] == 1 and ev["extra"] == 0
    assert ev["precision"] == pytest.approx(0.75) and ev["recall"] == pytest.approx(0.75)
    assert ev["f1"] == pytest.approx(0.75)
    assert ev["per_pad"]["tom"] == {"f1": pytest.approx(2 * 1.0 * 0.5 / 1.5), "precision": 1.0, "recall": 0.5,
                                    "tp": 1, "n_notes": 2, "n_hits": 1}  # fmt: skip
    assert ev["per_pad"]["snare"]["precision"] == pytest.approx(2 / 3)
    assert ev["notes"][1]["status"] == "wrong_pad" and ev["notes"][1]["hit_pad"] == "snare"


def test_extra_hits():
    hits = perfect_hits() + [Hit(0.3, "snare", 40), Hit(-0.5, "tom", 20)]  # one in a rest, one in the count-in
    ev = evaluate_performance(SCORE, hits)
    assert ev["tp"] == 4 and ev["extra"] == 2 and ev["wrong_pad"] == 0 and ev["missed"] == 0
    assert ev["precision"] == pytest.approx(4 / 6) and ev["recall"] == 1.0
    assert ev["f1"] == pytest.approx(2 * (4 / 6) / (4 / 6 + 1))
    assert ev["timing_mean_abs_ms"] == pytest.approx(0.0, abs=1e-9)  # extras do not enter the timing figures


def test_missed_notes_and_no_hits():
    ev = evaluate_performance(SCORE, perfect_hits()[:2])
    assert ev["tp"] == 2 and ev["missed"] == 2 and ev["extra"] == 0
    assert ev["precision"] == 1.0 and ev["recall"] == 0.5 and ev["f1"] == pytest.approx(2 / 3)
    assert [n["status"] for n in ev["notes"]] == ["hit", "hit", "missed", "missed"]
    empty = evaluate_performance(SCORE, [])
    assert empty["f1"] == 0.0 and empty["missed"] == 4
    assert empty["timing_mean_abs_ms"] is None and empty["velocity_error"] is None
    assert "n/a" in summary_line(empty)


def test_timing_statistics_and_matching():
    errors_ms = [1.0, -2.0, 3.0, 20.0]
    hits = [Hit(n.time_s + e / 1e3, n.pad, n.velocity) for n, e in zip(SCORE.notes, errors_ms, strict=True)]
    ev = evaluate_performance(SCORE, list(reversed(hits)))  # order of the hits does not matter
    assert ev["timing_mean_abs_ms"] == pytest.approx(6.5)
    assert ev["timing_median_abs_ms"] == pytest.approx(2.5)
    assert ev["timing_p95_abs_ms"] == pytest.approx(3.0 + 0.85 * 17.0)  # numpy's linear interpolation
    assert ev["timing_max_abs_ms"] == pytest.approx(20.0)
    assert ev["timing_signed_mean_ms"] == pytest.approx(5.5)
    assert match_notes(SCORE, hits) == {0: 0, 1: 1, 2: 2, 3: 3}
    with pytest.raises(ValueError, match="window_s"):
        evaluate_performance(SCORE, hits, window_s=0.0)
