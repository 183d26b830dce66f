"""Pictures and sound of a drum performance: a score-vs-hits timeline (PNG) and a video with drum audio (MP4).

* :func:`plot_timeline`: pads on the y axis, score time on x; notes as open circles (size ~ velocity), hits
  as filled markers (green: matched within the window, red: wrong pad or extra), a line from each note to its
  matched hit.
* :func:`synthesize_hits`: one sound per pad, loudness from the hit velocity -- a snare is a filtered noise
  burst with a short 180 Hz body, a tom a decaying sine with a small pitch drop (its pitch rises with the pad's
  position in the kit order), other pads a short click; amplitude ``(velocity / 127) ** 1.5``.
* :func:`write_video` (from :mod:`blend_rl.video`, re-exported): frames (RGB ``uint8``) + a mono track muxed by
  imageio-ffmpeg's bundled ffmpeg (H.264 + AAC), written atomically; :func:`video_has_audio` checks a file for an
  audio stream with the same binary.

Frames come from MuJoCo's offscreen renderer (headless: ``MUJOCO_GL=egl``; the env falls back to EGL itself
when nothing is set and there is no display), see :func:`blend_rl.drum.evaluate.record_video`.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

import numpy as np

from blend_rl.envs.drumkit.hits import Hit
from blend_rl.envs.drumkit.score import Score
from blend_rl.video import ffmpeg_exe, video_has_audio, write_video, write_wav

__all__ = [
    "FrameGrabber",
    "ffmpeg_exe",
    "plot_timeline",
    "synthesize_hits",
    "video_has_audio",
    "write_video",
    "write_wav",
]


def plot_timeline(
    path: str | os.PathLike[str],
    score: Score,
    hits: Sequence[Hit],
    evaluation: dict[str, Any] | None = None,
    pads: Sequence[str] | None = None,
    title: str | None = None,
) -> None:
    """Write a PNG timeline of ``score`` against ``hits`` (score time); ``evaluation`` (eval.json) colours it."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    used = [n.pad for n in score.notes] + [h.pad for h in hits]
    order = [p for p in (pads or ()) if p in used]
    order += sorted(set(used) - set(order))
    row = {p: i for i, p in enumerate(order)}
    matched: dict[tuple[float, str], float] = {}
    if evaluation is not None:
        for note in evaluation.get("notes", []):
            if note.get("status") == "hit":
                matched[(round(note["hit_time_s"], 9), note["pad"])] = note["time_s"]

    fig, ax = plt.subplots(figsize=(max(7.0, 2.5 + 1.2 * (score.duration_s + 1.0)), 1.4 + 0.7 * max(1, len(order))))
    for n in score.notes:
        ax.scatter(n.time_s, row[n.pad], s=30 + 1.6 * n.velocity, facecolors="none", edgecolors="black",
                   linewidths=1.2, zorder=2)  # fmt: skip
    for h in hits:
        onset = matched.get((round(h.time_s, 9), h.pad))
        ok = onset is not None
        ax.scatter(h.time_s, row[h.pad], s=12 + 0.8 * h.velocity, marker="o" if ok else "x",
                   color="tab:green" if ok else "tab:red", zorder=3)  # fmt: skip
        if ok:
            ax.plot([onset, h.time_s], [row[h.pad]] * 2, color="tab:green", linewidth=1.0, zorder=1)
    ax.set_yticks(range(len(order)), order)
    ax.set_ylim(-0.6, len(order) - 0.4)
    ax.set_xlabel("score time [s]")
    ax.grid(axis="x", alpha=0.3)
    if title is None and evaluation is not None:
        mean = evaluation.get("timing_mean_abs_ms")
        title = (f"{score.name}: F1 {evaluation['f1']:.3f}, mean |error| "
                 + ("n/a" if mean is None else f"{mean:.2f} ms"))  # fmt: skip
    ax.set_title(title or score.name)
    ax.scatter([], [], facecolors="none", edgecolors="black", label="note (size ~ velocity)")
    ax.scatter([], [], color="tab:green", label="hit, matched")
    ax.scatter([], [], color="tab:red", marker="x", label="hit, unmatched")
    times = [n.time_s for n in score.notes] + [h.time_s for h in hits]
    if times:
        ax.set_xlim(min(times) - 0.15, max(times) + 0.15)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small", frameon=False)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


class FrameGrabber:
    """``on_step(k, env)`` callback of a play: renders a frame whenever the simulation passes the next frame time.

    ``frames`` collects ``(H, W, 3)`` uint8 images at ``fps`` (performance time, from the reset); with ``until_s``
    no frame after that time is rendered (the play itself goes on).
    """

    def __init__(self, fps: int, until_s: float | None = None):
        self.fps, self.until_s = int(fps), until_s
        self.frames: list[np.ndarray] = []

    def __call__(self, _: int, env) -> None:
        while True:
            t = len(self.frames) / self.fps
            if t > float(env.data.time) + 1e-9 or (self.until_s is not None and t > self.until_s):
                return
            self.frames.append(np.array(env.render(), copy=True))


def synthesize_hits(
    hits: Sequence[Hit],
    duration_s: float,
    *,
    rate: int = 22050,
    offset_s: float = 0.0,
    pads: Sequence[str] = ("snare", "tom"),
    seed: int = 0,
) -> np.ndarray:
    """Mono float32 audio in [-1, 1] with one drum sound per hit at ``hit.time_s + offset_s``."""
    n = max(1, int(round(duration_s * rate)))
    out = np.zeros(n, dtype=np.float64)
    rng = np.random.default_rng(seed)
    order = list(pads)
    for h in hits:
        start = int(round((h.time_s + offset_s) * rate))
        if start >= n or start < 0:
            continue
        gain = (max(1, min(127, int(h.velocity))) / 127.0) ** 1.5
        t = np.arange(int(0.5 * rate)) / rate
        if "snare" in h.pad:
            noise = rng.standard_normal(t.size)
            noise = np.convolve(noise, np.ones(3) / 3, mode="same")  # take the harshest highs off
            sound = 0.8 * noise * np.exp(-t / 0.07) + 0.5 * np.sin(2 * np.pi * 180 * t) * np.exp(-t / 0.04)
        elif "tom" in h.pad or "kick" in h.pad:
            idx = order.index(h.pad) if h.pad in order else 0
            f0 = 110.0 * (1.0 + 0.15 * idx)
            phase = 2 * np.pi * (f0 * t - 0.25 * f0 * 0.15 * (1 - np.exp(-t / 0.15)))  # small pitch drop
            sound = np.sin(phase) * np.exp(-t / 0.25)
        else:
            sound = rng.standard_normal(t.size) * np.exp(-t / 0.01)
        end = min(n, start + sound.size)
        out[start:end] += gain * sound[: end - start]
    return np.tanh(out).astype(np.float32)  # soft limiter: loud overlaps saturate instead of wrapping
