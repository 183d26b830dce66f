"""The files of one drum performance's evaluation, shared by the trajectory runner and the policy player.

:func:`write_evaluation` writes ``hits.csv``, ``eval.json`` and ``timeline.png`` (the contract of ARCHITECTURE.md,
"Drumming"); :func:`record_video` films a trajectory's playback with its synthesized hits.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from blend_rl.drum.metrics import DEFAULT_WINDOW_S, evaluate_performance
from blend_rl.drum.playback import Performance, play_targets
from blend_rl.envs.drumkit.hits import write_hits_csv
from blend_rl.envs.drumkit.score import Score
from blend_rl.run_folder import atomic_write, atomic_write_json

if TYPE_CHECKING:  # annotations only: evaluating a policy imports nothing of the optimiser
    from blend_rl.drum.trajopt import DrumSetup

__all__ = ["POLICY_HINT", "record_video", "write_evaluation"]

#: The command that makes a drumming policy run (named by the messages about a missing or unfit one).
POLICY_HINT = "python train.py experiment=drum_sac"


def write_evaluation(
    out_dir: Path,
    pads,
    score: Score,
    perf: Performance,
    *,
    window_s: float = DEFAULT_WINDOW_S,
    extra: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Write ``hits.csv``, ``eval.json`` and ``timeline.png`` for one performance; returns the eval dict.

    ``pads``: the kit's pad names in kit order (``DrumSetup.pads``, ``DrumKitEnv.pad_names``)."""
    from blend_rl.drum.media import plot_timeline

    out_dir.mkdir(parents=True, exist_ok=True)
    ev = evaluate_performance(score, perf.hits, window_s=window_s, pads=pads)
    ev["env_reward_terms"] = perf.reward_terms
    ev["env_return"] = perf.episode_return
    ev["clipped_steps"] = perf.clipped_steps
    ev.update(extra or {})
    # each file whole or not at all (a full disk leaves no 0-byte hits.csv)
    with atomic_write(out_dir / "hits.csv") as tmp:
        write_hits_csv(tmp, perf.hits)
    atomic_write_json(out_dir / "eval.json", ev)
    with atomic_write(out_dir / "timeline.png") as tmp:
        plot_timeline(tmp, score, perf.hits, ev, pads=pads)
    return ev


def record_video(
    path: Path, setup: DrumSetup, score: Score, targets: np.ndarray, *, fps: int = 25, rate: int = 22050
) -> Performance:
    """Play ``targets`` in a rendering env, write ``path`` (MP4 with the synthesized hits), return the play."""
    from blend_rl.drum.media import FrameGrabber, synthesize_hits, write_video

    if setup.env.render_mode != "rgb_array":
        raise ValueError("record_video needs a DrumSetup built with render=True")
    grab = FrameGrabber(fps)
    perf = play_targets(setup, score, targets, on_step=grab)
    audio = synthesize_hits(perf.hits, len(grab.frames) / fps, rate=rate, offset_s=setup.count_in_s, pads=setup.pads)
    with atomic_write(path) as tmp:  # no cut mp4 after a full disk or a kill
        write_video(tmp, grab.frames, fps, audio, rate)
    return perf
