"""Bad input files: MIDI files say what they hold, and a run's saved config is data (its resolvers never run)."""

from pathlib import Path

import mido
import pytest
from omegaconf import OmegaConf

from blend_rl.config import load_saved_config
from blend_rl.envs.drumkit.score import ScoreError, load_score

KIT = ["snare", "tom"]


def _midi(path: Path, channel: int, n: int) -> Path:
    mid = mido.MidiFile(ticks_per_beat=480)
    track = mido.MidiTrack()
    mid.tracks.append(track)
    for _ in range(n):
        track.append(mido.Message("note_on", channel=channel, note=60, velocity=90, time=240))
        track.append(mido.Message("note_off", channel=channel, note=60, velocity=0, time=10))
    mid.save(path)
    return path


def test_a_midi_file_without_drums_says_which_channels_have_notes(tmp_path):
    path = _midi(tmp_path / "melody.mid", channel=0, n=8)
    with pytest.raises(ScoreError) as err:
        load_score(path, kit_pads=KIT)
    assert str(err.value) == (
        f"score 'melody' ({path}) is empty: no notes on channel 10 (8 notes on channel 1; "
        "drums are read from channel 10)"
    )
    silent = _midi(tmp_path / "silent.mid", channel=9, n=0)
    with pytest.raises(ScoreError, match=r"no notes on channel 10 \(no notes on any channel; drums are read"):
        load_score(silent, kit_pads=KIT)


def test_a_truncated_midi_file_says_so(tmp_path):
    truncated = tmp_path / "cut.mid"
    truncated.write_bytes(b"MThd\x00\x00\x00\x06\x00\x01\x00\x01\x01\xe0MTrk\x00\x00\x01\x00\x00\x99")
    with pytest.raises(ScoreError) as err:
        load_score(truncated, kit_pads=KIT)
    assert str(err.value) == f"{truncated} is not a readable MIDI file: file ends early (truncated?) after 24 bytes"
    whole = _midi(tmp_path / "whole.mid", channel=9, n=4).read_bytes()
    (tmp_path / "half.mid").write_bytes(whole[: len(whole) - 7])
    with pytest.raises(ScoreError, match="file ends early"):
        load_score(tmp_path / "half.mid", kit_pads=KIT)


@pytest.fixture
def probe():
    """A resolver that records every call: a loaded config must never call it."""
    calls = []
    OmegaConf.register_new_resolver("blend_rl_test_probe", lambda *a: calls.append(a) or "probed", replace=True)
    yield calls
    OmegaConf.clear_resolver("blend_rl_test_probe")


def _saved(folder: Path, text: str) -> Path:
    (folder / ".hydra").mkdir(parents=True)
    path = folder / ".hydra" / "config.yaml"
    path.write_text(text)
    return path


def test_saved_config_resolvers_stay_text(tmp_path, probe, monkeypatch):
    monkeypatch.setenv("BLEND_RL_TEST_SECRET", "leaked")
    path = _saved(
        tmp_path,
        "a: ${oc.env:BLEND_RL_TEST_SECRET}\nb: ${blend_rl_test_probe:x}\nn: 3\nm: ${n}\n"
        "l: ['${oc.env:BLEND_RL_TEST_SECRET}', 'x ${blend_rl_test_probe:} y']\n",
    )
    cfg = load_saved_config(path)
    data = OmegaConf.to_container(cfg, resolve=True)
    assert data == {
        "a": "${oc.env:BLEND_RL_TEST_SECRET}",
        "b": "${blend_rl_test_probe:x}",
        "n": 3,
        "m": 3,
        "l": ["${oc.env:BLEND_RL_TEST_SECRET}", "x ${blend_rl_test_probe:} y"],
    }
    assert cfg.a == "${oc.env:BLEND_RL_TEST_SECRET}" and list(cfg.l)[1] == "x ${blend_rl_test_probe:} y"
    assert probe == []


def test_evaluate_report_and_resume_read_saved_configs_as_data(tmp_path, probe, monkeypatch):
    from blend_rl.errors import BlendError
    from blend_rl.experiments.drum_trajopt import _run_config
    from blend_rl.neural.checkpoint import _original_overrides
    from blend_rl.report import _read_config

    # resolved, the run would pass for a trajectory run; read as data it is a run of another experiment
    monkeypatch.setenv("BLEND_RL_TEST_SECRET", "drum_trajopt")
    run = tmp_path / "run"
    _saved(run, "runner: ${oc.env:BLEND_RL_TEST_SECRET}\nenv:\n  kind: ${blend_rl_test_probe:}\n")
    with pytest.raises(
        BlendError,
        match=r"is a '\$\{oc.env:BLEND_RL_TEST_SECRET\}' run on env "
        r"'\$\{blend_rl_test_probe:\}', which evaluate.py does not play",
    ):
        _run_config(run)
    assert _read_config(run)["runner"] == "${oc.env:BLEND_RL_TEST_SECRET}"
    (run / ".hydra" / "overrides.yaml").write_text("- algo.lr=${blend_rl_test_probe:}\n- resume=x\n")
    assert _original_overrides(run) == "algo.lr=${blend_rl_test_probe:} "
    assert probe == []
