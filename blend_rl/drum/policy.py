"""Playing scores with a learned drumming policy: validation scores, evaluation during training, ``evaluate.py``.

A policy run (``experiment=drum_sac``, or a nested run of ``experiment=drum_blend``) is an ordinary neural run
folder whose ``env`` is ``drumkit``. It is score-conditioned: DrumKit-v0's observation carries the next
``env.n_upcoming`` notes, so the same network plays any score within the training limits.

* :func:`validation_scores`: the fixed validation set, drawn by the training-score generator (same limits) from a
  seed of its own, so no training episode ever plays one of them;
* :func:`play_policy`: one deterministic performance of a score (hits, reward terms, optional video frames);
* :class:`DrumEvaluator`: what the training loop calls at every evaluation: plays the validation scores and
  returns onset F1, timing and velocity figures (``eval/drum/<figure>`` in TensorBoard) plus a short video;
* :func:`shipped_policy_dir`: the default policy that ``python evaluate.py score=<file.mid>`` plays.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from blend_rl.drum.metrics import DEFAULT_WINDOW_S, evaluate_performance
from blend_rl.drum.playback import Performance, play_episode
from blend_rl.envs.drumkit.score import Score
from blend_rl.paths import resolve_path

__all__ = [
    "DRUM_FIGURES",
    "VALIDATION_SEED",
    "DrumEvaluator",
    "check_out",
    "evaluate_folder",
    "evaluate_policy_run",
    "folder_name",
    "make_drum_env",
    "play_policy",
    "record_policy_video",
    "shipped_policy_dir",
    "validation_scores",
    "video_options",
]

#: Seed of the validation-score generator (training scores come from the env's own, run-seeded stream).
VALIDATION_SEED = 20_261_213
#: Figures averaged over the validation scores (``eval/drum/<name>``; kept in every ``evals`` entry).
DRUM_FIGURES = (
    "f1",
    "precision",
    "recall",
    "timing_mean_abs_ms",
    "timing_median_abs_ms",
    "timing_p95_abs_ms",
    "velocity_error",
    "wrong_pad",
    "extra",
    "missed",
)
#: The shipped default policy (a trimmed run folder: ``policy.pt`` + ``.hydra/config.yaml`` + ``metrics.json``).
SHIPPED_POLICY = "data/drum/policy"


def shipped_policy_dir() -> Path:
    """The folder of the default drumming policy shipped with the repository."""
    return resolve_path(SHIPPED_POLICY)


def make_drum_env(env_options: Mapping[str, Any], render: bool = False):
    """A plain (gymnasium, not TorchRL) DrumKit-v0 with ``env_options`` (from
    :func:`blend_rl.drum.config.drumkit_options`)."""
    from blend_rl.envs.drumkit.env import DrumKitEnv

    opts = dict(env_options)
    if opts.get("skills") is not None:
        opts["skills"] = str(resolve_path(opts["skills"]))
    return DrumKitEnv(opts, render_mode="rgb_array" if render else None)


def validation_scores(env, n: int, seed: int = VALIDATION_SEED) -> list[Score]:
    """``n`` scores from the env's training-score generator and limits, drawn from ``seed`` (not the env's stream)."""
    rng = np.random.default_rng(seed)
    return [env.random_training_score(rng, name=f"validation_{i}") for i in range(int(n))]


class _Actor:
    """numpy observation -> deterministic numpy action of a TorchRL actor module or a ``LoadedPolicy``."""

    def __init__(self, policy: Any, device: str | torch.device = "cpu"):
        from tensordict import TensorDict

        self._td = TensorDict
        self.device = torch.device(device)
        self.module = policy.actor if hasattr(policy, "actor") and hasattr(policy, "q_nets") else policy

    @torch.no_grad()
    def __call__(self, obs: np.ndarray) -> np.ndarray:
        from torchrl.envs.utils import ExplorationType, set_exploration_type

        td = self._td({"observation": torch.as_tensor(obs, dtype=torch.float32, device=self.device)[None]}, [1])
        with set_exploration_type(ExplorationType.DETERMINISTIC):
            out = self.module(td)
        return out.get("action")[0].cpu().numpy()


def play_policy(
    env,
    policy: Any,
    score: Score,
    *,
    device: str | torch.device = "cpu",
    on_step: Callable[[int, Any], None] | None = None,
    seed: int | None = None,
) -> Performance:
    """One deterministic performance of ``score`` by ``policy`` in ``env`` (a DrumKit-v0 from :func:`make_drum_env`).

    ``seed`` fixes the start posture (the noise ``env.init_noise`` of the play's reset): the same seed, the same
    performance (None: the env's own stream goes on). ``on_step(k, env)`` is called after the reset (``k = -1``)
    and after every control step (video frames). ``clipped_steps`` counts steps where the policy asked for the
    largest target change on some joint.
    """
    if seed is not None:
        env.reset(seed=int(seed))  # seeds the env's stream, which the play's own reset then draws the posture from
    actor = _Actor(policy, device)

    def act(_: int, obs: np.ndarray) -> tuple[np.ndarray, bool]:
        a = actor(obs)
        return a, bool(np.any(np.abs(a) >= 1.0 - 1e-6))

    return play_episode(env, score, act, on_step)


def _mean(values: Sequence[float | None]) -> float | None:
    vals = [float(v) for v in values if v is not None and math.isfinite(float(v))]
    return sum(vals) / len(vals) if vals else None


class DrumEvaluator:
    """Validation of a drumming policy during training: plays the fixed validation scores, returns the figures.

    Args:
        env_options: DrumKit-v0 options of the run (``drumkit_options(cfg.env)``).
        n_scores: validation scores (``algo.eval_episodes``).
        video_s: seconds of the first validation score rendered into the evaluation video (0: no video).
        fps: video frame rate.
        window_s: onset matching window for F1 / timing.
    """

    def __init__(
        self,
        env_options: Mapping[str, Any],
        n_scores: int,
        *,
        video_s: float = 4.0,
        fps: int = 25,
        window_s: float = DEFAULT_WINDOW_S,
        device: str | torch.device = "cpu",
    ):
        self.env = make_drum_env(env_options)
        self.scores = validation_scores(self.env, n_scores)
        self.video_s, self.fps, self.window_s, self.device = float(video_s), int(fps), float(window_s), device
        self.tag = "drum"  # TensorBoard: eval/drum/<figure>
        self._render_env = make_drum_env(env_options, render=True) if self.video_s > 0 else None

    def __call__(self, policy: Any) -> tuple[dict[str, float | None], np.ndarray | None]:
        """``(figures, video)``: the means of :data:`DRUM_FIGURES` over the validation scores (None where no note was
        matched) and the video frames ``(T, H, W, 3)`` uint8 (None without video).

        Validation score ``i`` is played from the start posture of seed ``i`` (``env.init_noise``), at every
        evaluation and in every run: the figures change only with the policy, and a re-run repeats them."""
        evs = []
        for i, score in enumerate(self.scores):
            perf = play_policy(self.env, policy, score, device=self.device, seed=i)
            evs.append(evaluate_performance(score, perf.hits, window_s=self.window_s, pads=self.env.pad_names))
        figures = {k: _mean([ev.get(k) for ev in evs]) for k in DRUM_FIGURES}
        for k in ("wrong_pad", "extra", "missed"):  # counts: totals over the set read better than means
            figures[k] = float(sum(ev[k] for ev in evs))
        return figures, self.video(policy) if self._render_env is not None else None

    def video(self, policy: Any) -> np.ndarray:
        """The first ``video_s`` seconds (performance time) of the first validation score, rendered."""
        from blend_rl.drum.media import FrameGrabber

        grab = FrameGrabber(self.fps, until_s=self.video_s)
        # seed 0: the start posture of validation score 0's scored play
        play_policy(self._render_env, policy, self.scores[0], device=self.device, on_step=grab, seed=0)
        return np.stack(grab.frames)

    def close(self) -> None:
        self.env.close()
        if self._render_env is not None:
            self._render_env.close()


# ------------------------------------------------------------------------------------------------ evaluate.py


def record_policy_video(
    path: Path,
    env,
    policy: Any,
    score: Score,
    *,
    fps: int = 25,
    rate: int = 22050,
    device: str | torch.device = "cpu",
    seed: int | None = None,
) -> Performance:
    """Play ``score`` with ``policy`` in a rendering ``env`` (start posture of ``seed``, as :func:`play_policy`);
    write ``path`` (MP4 + synthesized hits); return the play."""
    from blend_rl.drum.media import FrameGrabber, synthesize_hits, write_video

    grab = FrameGrabber(fps)
    perf = play_policy(env, policy, score, device=device, on_step=grab, seed=seed)
    audio = synthesize_hits(
        perf.hits, len(grab.frames) / fps, rate=rate, offset_s=float(env.config.count_in_s), pads=env.pad_names
    )
    from blend_rl.run_folder import atomic_write

    with atomic_write(path) as tmp:  # no cut mp4 after a full disk or a kill
        write_video(tmp, grab.frames, fps, audio, rate)
    return perf


def folder_name(name: str) -> str:
    """A score (or env) name as a folder name: letters, digits, ``-_.``; the file extension dropped."""
    keep = "".join(c if c.isalnum() or c in "-_." else "_" for c in Path(name).stem)
    return keep.strip("._") or "score"


def check_out(cfg: Any, run_dir: Path) -> None:
    """Refuse ``out`` = the run folder, whose training-time evaluation files would be overwritten."""
    from blend_rl.errors import BlendError

    if cfg.out is not None and Path(cfg.out).resolve() == run_dir.resolve():
        raise BlendError(
            f"out={cfg.out} is the run folder itself: its training-time eval.json, hits.csv and "
            f"timeline.png would be overwritten; leave out= unset (the evaluation then goes to "
            f"{run_dir / 'evaluate'}/...) or choose another folder"
        )


def evaluate_folder(cfg: Any, run_dir: Path, label: str, *, default: bool = False) -> Path:
    """Where an evaluation writes: ``out``, else ``<run>/evaluate/<label>_<seed>[_best]/`` (``outputs/evaluate/...``
    for the shipped policy); refuses ``out`` = the run folder, whose training-time files would be overwritten."""
    check_out(cfg, run_dir)
    if cfg.out is not None:
        return Path(cfg.out)
    name = f"{folder_name(label)}_{int(cfg.seed)}" + ("_best" if str(cfg.policy) == "best" else "")
    return (Path("outputs") / "evaluate" if default else run_dir / "evaluate") / name


def video_options(cfg: Any, env_options: dict[str, Any]) -> dict[str, Any]:
    """``env_options`` with evaluate's ``drop_unknown`` (when set) and its video keys (camera, frame size): how a
    performance is filmed is evaluate's choice, not the run's (its training config may predate the player camera)."""
    opts = dict(env_options)
    if cfg.get("drop_unknown") is not None:
        opts["drop_unknown"] = bool(cfg.drop_unknown)
    opts.update(camera=str(cfg.camera), render_width=int(cfg.video_width), render_height=int(cfg.video_height))
    return opts


def evaluate_policy_run(cfg: Any, run_dir: Path, train_cfg: Any, *, default: bool, say: Callable[[str], None]) -> dict:
    """``python evaluate.py [run=<policy run>] score=<file.mid>``: one performance by a learned drumming policy.

    Writes ``hits.csv``, ``eval.json``, ``timeline.png`` (and ``performance.mp4`` with ``video=true``) into the
    evaluation's own folder: ``out``, else ``<run>/evaluate/<score>_<seed>/`` (``_best`` added for
    ``policy=best``), or ``outputs/evaluate/<score>_<seed>/`` for the shipped default policy (the repository's
    copy stays untouched); the run's training-time files are never overwritten. Without ``score`` the first
    validation score is played. ``drop_unknown`` (when set) overrides the run's own ``env.drop_unknown``; the
    video is filmed with evaluate's ``camera``, ``video_width`` x ``video_height``.
    """
    import time

    from blend_rl.drum.config import drumkit_options
    from blend_rl.drum.evaluate import POLICY_HINT, write_evaluation
    from blend_rl.drum.metrics import summary_line
    from blend_rl.envs.drumkit.score import load_score
    from blend_rl.errors import BlendError
    from blend_rl.neural.saved_policy import PolicyError, load_policy

    t_start = time.perf_counter()
    check_out(cfg, run_dir)
    try:
        env = make_drum_env(video_options(cfg, drumkit_options(train_cfg.env)), render=bool(cfg.video))
    except (ValueError, TypeError, OSError) as exc:
        raise BlendError(f"cannot build the drum kit of {run_dir}/.hydra/config.yaml: {exc}") from exc
    try:
        try:
            from blend_rl.neural.saved_policy import BEST_POLICY_FILE, POLICY_FILE

            which = str(cfg.get("policy", "final"))  # checked by check_evaluate_config
            policy_file = BEST_POLICY_FILE if which == "best" else POLICY_FILE
            policy = load_policy(run_dir, cfg.get("device", "cpu"), filename=policy_file)
        except PolicyError as exc:
            raise BlendError(f"{exc} (a drumming policy comes from `{POLICY_HINT}`)") from exc
        sig = policy.signature
        if (sig.get("observation_dim") != env.observation_space.shape[0]
                or sig.get("action_dim") != env.action_space.shape[0]):  # fmt: skip
            raise BlendError(f"the policy in {run_dir} expects observations of {sig.get('observation_dim')} and "
                             f"actions of {sig.get('action_dim')} values, its kit config gives "
                             f"{env.observation_space.shape[0]} and {env.action_space.shape[0]}; retrain it with "
                             f"`{POLICY_HINT}`")  # fmt: skip
        c = env.config
        if cfg.score is None:
            score = validation_scores(env, 1)[0]
            say(f"no score= given: playing validation score {score.name!r} ({len(score.notes)} notes)")
        else:
            spec = cfg.score
            try:
                from omegaconf import OmegaConf

                if OmegaConf.is_config(spec):
                    spec = OmegaConf.to_container(spec, resolve=True)
                score = load_score(
                    spec,
                    note_map=c.note_map,
                    kit_pads=env.pad_names,
                    min_gap_s=c.min_gap_s,
                    drop_unknown=c.drop_unknown,
                )
            except ValueError as exc:
                raise BlendError(str(exc)) from exc
        if score.duration_s > float(c.random_duration_s) + 1e-9:
            say(
                f"note: {score.name!r} lasts {score.duration_s:.1f} s, longer than the {c.random_duration_s:g} s "
                "training scores (the policy only sees the next notes, so length alone is not a problem)"
            )
        out_dir = evaluate_folder(cfg, run_dir, score.name, default=default)
        out_dir.mkdir(parents=True, exist_ok=True)
        files = ["hits.csv", "eval.json", "timeline.png"]
        say(
            f"playing {score.name!r} ({len(score.notes)} notes, {score.duration_s:.2f} s) with the policy of "
            f"{run_dir} ({policy.frames} training frames)"
        )
        seed = int(cfg.get("seed", 0))  # the start posture: seed s plays as bench/drum_policy.py's play s
        if cfg.video:
            perf = record_policy_video(
                out_dir / "performance.mp4",
                env,
                policy,
                score,
                fps=int(cfg.video_fps),
                rate=int(cfg.audio_rate),
                seed=seed,
            )
            files.append("performance.mp4")
        else:
            perf = play_policy(env, policy, score, seed=seed)
        ev = write_evaluation(out_dir, env.pad_names, score, perf, window_s=float(cfg.window_s),
                              extra={"run": str(run_dir), "source": "policy", "policy_frames": int(policy.frames),
                                     "policy_file": policy_file,
                                     "elapsed_s": time.perf_counter() - t_start})  # fmt: skip
    finally:
        env.close()
    print(f"\nevaluation of {run_dir} on {score.name!r} (learned policy) -> {out_dir.resolve()}: {', '.join(files)}")
    print(summary_line(ev))
    return ev
