"""``python evaluate.py run=<neural run>`` for gymnasium envs: episodes of a trained policy, their return, a video.

The gymnasium branch of ``evaluate.py`` (the drumming runs have their own, :mod:`blend_rl.drum.policy` and
:func:`blend_rl.experiments.drum_trajopt.evaluate_run`), like rl-zoo3's ``enjoy`` or CleanRL's ``--capture-video``:

* the policy of a finished run folder (``policy.pt``, :func:`blend_rl.neural.saved_policy.load_policy`) plays
  ``episodes`` deterministic episodes (SAC: the actor's mode; soft-Q: greedy in its Q-values) in the run's own env
  (:func:`blend_rl.neural.envs.make_env` on its ``.hydra/config.yaml``: the same reward, sub-reward and time
  limit as its training-time evaluations), seeded with ``seed`` (episode ``i`` is the ``i``-th reset of that
  stream: the same seed, the same episodes);
* ``eval.json`` holds every episode's return (the reward the run trained on) and full return (the sum of all
  reward terms: the env's own reward), their mean, standard deviation (``ddof=1``) and a 95 % BCa bootstrap CI of
  the mean (``scipy.stats.bootstrap``, 10 000 resamples, seeded), and the lengths;
* with ``video``, ``performance.mp4`` holds every step of the first episode rendered by gymnasium
  (``render_mode="rgb_array"``; MuJoCo headless with ``MUJOCO_GL=egl``) at ``video_width`` x ``video_height``,
  playing at the env's ``render_fps`` (real time); written atomically (:func:`blend_rl.video.write_video`).

Files go into ``<run>/evaluate/<env>_<seed>/`` (``_best`` added for ``policy=best``) or ``out``: never into the
run folder itself.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["CONFIDENCE", "GreedyPolicy", "evaluate_gym_run", "play_episodes", "return_statistics"]

CONFIDENCE = 0.95
N_RESAMPLES = 10_000
#: Env kinds gymnasium renders as rgb_array here (Taxi's renderer needs pygame, which blend_rl does not install).
VIDEO_KINDS = ("gym",)


class GreedyPolicy:
    """``td -> td`` with ``"action"``: the deterministic action of a :class:`~blend_rl.neural.saved_policy.LoadedPolicy`
    (SAC: the TanhNormal actor's mode under ``ExplorationType.DETERMINISTIC``; soft-Q: ``argmax_a Q(s, a)``, the
    warm-start prior included), as the training loop's evaluations act."""

    def __init__(self, policy):
        self.policy = policy
        self.key = policy.signature.get("observation_key", "observation")

    def __call__(self, td):
        import torch

        with torch.no_grad():
            if self.policy.discrete:
                td.set("action", self.policy.q_all(td.get(self.key)).argmax(-1))
                return td
            return self.policy.actor(td)


def play_episodes(
    env, policy: Callable, episodes: int, *, on_step: Callable[[int, int], None] | None = None
) -> list[dict[str, float]]:
    """``episodes`` deterministic episodes of ``policy`` in the TorchRL ``env`` (from :func:`make_env`).

    Returns per episode ``{"return", "return_full", "length"}``. ``on_step(episode, step)`` is called after the
    reset (``step = 0``) and after every step (``step = k``), e.g. to render a frame."""
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    from blend_rl.neural.envs import TERMS_KEY, time_limit

    limit = time_limit(env)
    out = []
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        for i in range(int(episodes)):
            td = env.reset()
            if on_step is not None:
                on_step(i, 0)
                steps = [0]

                def callback(_env, _td, i=i, steps=steps):
                    steps[0] += 1
                    on_step(i, steps[0])
            else:
                callback = None
            roll = env.rollout(
                limit, policy, callback=callback, auto_reset=False, tensordict=td, break_when_any_done=True
            )
            if on_step is not None and steps[0] < roll.shape[-1]:  # TorchRL skips the callback after the last step
                on_step(i, int(roll.shape[-1]))
            nxt = roll.get("next")
            ret = float(nxt.get("reward").sum())
            terms = nxt.get(TERMS_KEY, None)
            full = float(sum(v.sum() for v in terms.values())) if terms is not None and len(terms.keys()) else ret
            out.append({"return": ret, "return_full": full, "length": int(roll.shape[-1])})
    return out


def return_statistics(values, seed: int = 0) -> dict[str, Any]:
    """``{"mean", "std", "ci95"}`` of per-episode ``values``: sample std (``ddof=1``; 0 for one episode) and a 95 %
    BCa bootstrap CI of the mean (None for one episode; the value twice when every episode returned the same)."""
    from scipy import stats

    x = np.asarray(values, dtype=float)
    mean = float(x.mean())
    if x.size < 2:
        return {"mean": mean, "std": 0.0, "ci95": None}
    std = float(x.std(ddof=1))
    if np.ptp(x) == 0:
        return {"mean": mean, "std": std, "ci95": [mean, mean]}
    ci = None
    for method in ("BCa", "percentile"):  # BCa is undefined for some tiny samples: fall back to the percentile CI
        res = stats.bootstrap(
            (x,),
            np.mean,
            confidence_level=CONFIDENCE,
            n_resamples=N_RESAMPLES,
            method=method,
            rng=np.random.default_rng(seed),
        )
        lo, hi = (float(v) for v in res.confidence_interval)
        if math.isfinite(lo) and math.isfinite(hi):
            ci = [lo, hi]
            break
    return {"mean": mean, "std": std, "ci95": ci}


def _write_json(path: Path, data: dict) -> None:
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        tmp.write_text(json.dumps(data, indent=2) + "\n")
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def _env_for_evaluation(env_cfg, render: tuple[int, int] | None):
    """The run's env config, with gymnasium's rgb_array rendering at ``render = (width, height)`` when asked."""
    from omegaconf import OmegaConf

    cfg = OmegaConf.create(OmegaConf.to_container(env_cfg, resolve=False))
    if render is not None:
        kwargs = dict(cfg.get("make_kwargs") or {})
        kwargs.update(render_mode="rgb_array", width=int(render[0]), height=int(render[1]))
        cfg.make_kwargs = kwargs
    return cfg


def evaluate_gym_run(cfg: Any, run_dir: Path, train_cfg: Any, *, say: Callable[[str], None]) -> dict:
    """``python evaluate.py run=<neural run>`` on a gymnasium env (see the module docstring); returns eval.json."""
    from blend_rl.errors import BlendError
    from blend_rl.neural.envs import env_signature, make_env
    from blend_rl.neural.saved_policy import BEST_POLICY_FILE, POLICY_FILE, PolicyError, load_policy

    t_start = time.perf_counter()
    kind, name = train_cfg.env.get("kind"), train_cfg.env.get("name")
    if cfg.score is not None:
        raise BlendError(
            f"score= plays drumming runs; {run_dir} is a {name} run: leave score out "
            f"(episodes={int(cfg.episodes)} episodes are played)"
        )
    video = bool(cfg.video)
    if video and kind not in VIDEO_KINDS:
        raise BlendError(
            f"video=true renders MuJoCo envs (env=pusher, env=halfcheetah); {run_dir} is a {name} run "
            f"(env.kind={kind}), which has no rgb_array renderer here: leave video out"
        )
    which = str(cfg.policy)
    policy_file = BEST_POLICY_FILE if which == "best" else POLICY_FILE
    try:
        policy = load_policy(run_dir, "cpu", filename=policy_file)
    except PolicyError as exc:
        raise BlendError(str(exc)) from exc
    seed = int(cfg.seed)
    out_dir = (
        Path(cfg.out)
        if cfg.out is not None
        else (run_dir / "evaluate" / f"{name}_{seed}{'_best' if which == 'best' else ''}")
    )
    size = (int(cfg.video_width), int(cfg.video_height))
    try:
        env = make_env(_env_for_evaluation(train_cfg.env, size if video else None), seed=seed)
    except Exception as exc:  # gymnasium / MuJoCo refusing the env (e.g. no EGL for rendering)
        raise BlendError(f"cannot build the env of {run_dir}/.hydra/config.yaml ({type(exc).__name__}: {exc})") from exc
    try:
        sig = env_signature(env)
        problems = [
            k
            for k in ("observation_dim", "action_kind", "action_dim", "n_actions")
            if sig.get(k) != policy.signature.get(k)
        ]
        if problems:
            raise BlendError(
                f"the policy in {run_dir} does not fit its own env config ({', '.join(problems)} differ: "
                f"{ {k: policy.signature.get(k) for k in problems} } in policy.pt, "
                f"{ {k: sig.get(k) for k in problems} } from .hydra/config.yaml)"
            )
        episodes = int(cfg.episodes)
        say(
            f"playing {episodes} deterministic episode(s) of {name} ({train_cfg.env.get('id') or kind}) with the "
            f"{policy.algo} policy of {run_dir} ({policy.frames} training frames), seed {seed}"
        )
        frames: list[np.ndarray] = []
        gym_env = env.base_env._env
        on_step = None
        if video:

            def on_step(episode: int, _step: int) -> None:
                if episode == 0:
                    frames.append(np.asarray(gym_env.render(), dtype=np.uint8).copy())

        results = play_episodes(env, GreedyPolicy(policy), episodes, on_step=on_step)
        fps = float(gym_env.metadata.get("render_fps") or 30)
    finally:
        env.close()
    returns = [r["return"] for r in results]
    full = [r["return_full"] for r in results]
    lengths = [r["length"] for r in results]
    stats = return_statistics(returns, seed)
    stats_full = return_statistics(full, seed)
    out_dir.mkdir(parents=True, exist_ok=True)
    files = ["eval.json"]
    if video:
        from blend_rl.video import write_video

        write_video(out_dir / "performance.mp4", frames, fps)
        files.append("performance.mp4")
    ev = {
        "run": str(run_dir),
        "source": "policy",
        "env": name,
        "env_id": train_cfg.env.get("id"),
        "env_kind": kind,
        "subreward": train_cfg.env.get("subreward"),
        "algo": policy.algo,
        "policy_file": policy_file,
        "policy_frames": int(policy.frames),
        "seed": seed,
        "episodes": len(results),
        "return_mean": stats["mean"],
        "return_std": stats["std"],
        "return_ci95": stats["ci95"],
        "return_full_mean": stats_full["mean"],
        "return_full_std": stats_full["std"],
        "return_full_ci95": stats_full["ci95"],
        "length_mean": float(np.mean(lengths)),
        "returns": returns,
        "returns_full": full,
        "lengths": lengths,
        "ci": f"{int(CONFIDENCE * 100)} % BCa bootstrap of the mean over episodes, {N_RESAMPLES} resamples",
        "video": "performance.mp4" if video else None,
        "video_frames": len(frames) if video else None,
        "video_fps": fps if video else None,
        "elapsed_s": time.perf_counter() - t_start,
    }
    _write_json(out_dir / "eval.json", ev)
    print(f"\nevaluation of {run_dir} ({name}, {policy.algo}) -> {out_dir.resolve()}: {', '.join(files)}")
    print(summary_line(ev))
    return ev


def summary_line(ev: dict) -> str:
    """``return <mean> +- <std> (std), 95 % CI [lo, hi] over N episodes; full return ...; length ...``."""

    def ci(c):
        return "no CI (1 episode)" if c is None else f"95 % CI [{c[0]:.2f}, {c[1]:.2f}]"

    text = (
        f"return {ev['return_mean']:.2f} +- {ev['return_std']:.2f} (std), {ci(ev['return_ci95'])} over "
        f"{ev['episodes']} episode(s)"
    )
    if ev.get("subreward"):
        text += f" (sub-reward {ev['subreward']}); full return {ev['return_full_mean']:.2f}"
    return text + f"; mean length {ev['length_mean']:.1f} steps"
