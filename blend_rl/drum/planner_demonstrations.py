"""Planner demonstrations for the drumming policy: trajectory optimisation on random scores, as policy actions.

``python -m blend_rl.drum.planner_demonstrations [--scores 24] [--seed 7] [--jobs 2]
[--out data/drum/planner_demos.npz]``
``python -m blend_rl.drum.planner_demonstrations --play-pads snare --out data/drum/planner_demos_snare.npz``
(a subskill)
``python -m blend_rl.drum.planner_demonstrations --merge a.npz b.npz --out data/drum/planner_demos.npz``
(``env.*`` overrides set the policy's env and score generator, ``algo.*`` ones the planner's settings.)

Learning the score-conditioned policy from scratch needs far more SAC updates than two CPU cores give in an hour
(measured: validation F1 0.06 after 30k frames, docs in RESULTS.md). The trajectory optimiser
(:mod:`blend_rl.drum.trajopt`, the thesis's own method) plays any score almost perfectly but needs ~15 s of
optimisation per score. This module runs it on random training scores (the generator and limits of
``experiment=drum_sac``, a seed of their own: never the validation scores) at the policy's control rate and
target-rate bound, and stores what a policy in ``env.action_mode=absolute`` would have to output to play the same
targets. ``experiment=drum_sac`` with ``algo.demos=<file>`` replays them through its own training env (so rewards,
sub-rewards and observations are the run's own), pre-trains on them and keeps them in a second replay buffer
(:mod:`blend_rl.neural.demo_replay`).

Subskill demonstrations (``--play-pads snare``): the planner plays only that pad's notes of each two-pad score and
the file stores the whole score, so a per-pad sub-policy (``experiment=drum_blend``, ``algo.subpolicy_demos``) sees
every note, as the composite does, and imitates a performance that ignores the other pad's notes: behaviour cloning
on the two-pad demonstrations would teach it to play both pads whatever its reward.

File format (``np.savez``, :data:`FORMAT` through :class:`blend_rl.versioned.FileFormat`): ``format`` =
``blend_rl.drum_planner_demos``, ``version`` = 1 (older files: ``format`` = ``blend_rl.drum_planner_demos.v1``, read
the same), ``meta`` (JSON: env options the actions
are valid for, per-score F1 / timing of the planner), and per score ``i``: ``score_<i>`` ``(n_notes, 3)``
``[time_s, pad index, velocity]`` and ``actions_<i>`` ``(n_steps, dof)`` float32 in ``[-1, 1]``.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from blend_rl.versioned import FileFormat

DEFAULT_OUT = "data/drum/planner_demos.npz"
#: Seed of the demonstration scores (validation scores use blend_rl.drum.policy.VALIDATION_SEED).
DEMO_SEED = 7
#: Env options that must match between the demonstrations and a run that uses them.
MATCH_KEYS = ("dof", "kit", "control_hz", "max_delta", "action_mode", "action_range", "count_in_s", "tail_s")


class DemoError(ValueError):
    """A demonstration file is missing, unreadable or made for other env settings (the message says the fix)."""


FORMAT = FileFormat(
    "blend_rl.drum_planner_demos",
    1,
    what="planner demonstrations",
    fix=f"make one with `python -m blend_rl.drum.planner_demonstrations --out {DEFAULT_OUT}`",
    error=DemoError,
)


def _one(args: tuple[dict, dict, list, int, list | None]) -> dict:
    """Plan one score (worker process): ``{"notes", "actions", "f1", "timing_mean_abs_ms", "seconds"}``.

    With ``play_pads`` the planner plays (and F1 / timing score) only the notes on those pads; ``notes`` stays the
    whole score."""
    import torch

    torch.set_num_threads(1)
    from blend_rl.drum.metrics import evaluate_performance
    from blend_rl.drum.trajopt import DrumSetup, TrajOptSettings, optimise_score, rate_bounded
    from blend_rl.envs.drumkit.score import Note, Score

    options, settings, notes, index, play_pads = args
    t0 = time.perf_counter()
    setup = DrumSetup({**options, "action_mode": "delta"})  # the planner plays delta actions; same rate bound
    try:
        score = Score(tuple(Note(t, p, v) for t, p, v in notes), name=f"demo_{index}")
        played_score = (
            score if play_pads is None else Score(tuple(n for n in score.notes if n.pad in play_pads), name=score.name)
        )
        center, half = _box(options, setup)
        if played_score.notes:
            result = optimise_score(setup, played_score, TrajOptSettings.from_mapping(settings))
            ev = evaluate_performance(played_score, result.performance.hits, pads=setup.pads)
            # The targets the env actually played (rate-bounded), then the absolute action that reaches each.
            played, _ = rate_bounded(setup, result.targets)
            f1, timing = float(ev["f1"]), ev["timing_mean_abs_ms"]
        else:  # nothing to play on these pads: rest at the ready posture for the whole performance
            played = np.repeat(setup.ready[None], setup.n_steps(score), axis=0)
            f1, timing = 1.0, None
        actions = np.clip((played - center) / half, -1.0, 1.0).astype(np.float32)
    finally:
        setup.close()
    return {
        "notes": [[n.time_s, setup.pads.index(n.pad), n.velocity] for n in score.notes],
        "actions": actions,
        "f1": f1,
        "timing_mean_abs_ms": timing,
        "seconds": time.perf_counter() - t0,
    }


def _box(options: Mapping[str, Any], setup) -> tuple[np.ndarray, np.ndarray]:
    """Center and half-width of the absolute-action box (as DrumKitEnv computes them)."""
    from blend_rl.envs.drumkit.env import DrumKitEnv

    env = DrumKitEnv({**options, "skills": None, "action_mode": "absolute"})
    try:
        return env._abs_center.copy(), env._abs_half.copy()
    finally:
        env.close()


def make_planner_demos(
    env_options: Mapping[str, Any],
    trajopt_settings: Mapping[str, Any],
    *,
    n_scores: int,
    seed: int = DEMO_SEED,
    jobs: int = 1,
    play_pads: list[str] | None = None,
    progress=None,
) -> dict:
    """Plan ``n_scores`` random training scores; returns the arrays and meta :func:`save_demos` writes.

    ``play_pads``: plan only the notes on these pads (subskill demonstrations); the scores keep every note.
    """
    from blend_rl.drum.policy import make_drum_env, validation_scores

    if env_options.get("action_mode") != "absolute":
        raise DemoError(
            "planner demonstrations are actions of env.action_mode=absolute (the drum_sac setting); "
            f"got action_mode={env_options.get('action_mode')!r}"
        )
    env = make_drum_env({**env_options, "skills": None})
    pads = env.pad_names
    if play_pads is not None:
        unknown = [p for p in play_pads if p not in pads]
        if unknown or not play_pads:
            env.close()
            raise DemoError(f"play_pads {list(play_pads)}: the kit's pads are {list(pads)}; name one or more of them")
        play_pads = list(play_pads)
    scores = validation_scores(env, n_scores, seed=seed)
    env.close()
    work = [
        (dict(env_options), dict(trajopt_settings), [[n.time_s, n.pad, n.velocity] for n in s.notes], i, play_pads)
        for i, s in enumerate(scores)
    ]
    results = []
    with contextlib.ExitStack() as stack:
        if jobs > 1:
            import multiprocessing as mp

            pool = stack.enter_context(mp.get_context("spawn").Pool(int(jobs)))
            planned = pool.imap(_one, work)
        else:
            planned = map(_one, work)
        for r in planned:
            results.append(r)
            if progress:
                progress(f"score {len(results)}/{n_scores}: F1 {r['f1']:.3f} ({r['seconds']:.0f} s)")
    match = {k: env_options.get(k) for k in MATCH_KEYS}
    generator = {
        k: env_options.get(k)
        for k in ("random_duration_s", "random_bpm_range", "random_grid", "random_off_grid_prob", "random_sustain_prob")
    }
    meta = {
        "env": match,
        "pads": list(pads),
        "seed": int(seed),
        "generator": generator,
        "play_pads": play_pads,  # null: every note played; else only these pads' notes (a subskill)
        "planner": {"f1": [r["f1"] for r in results], "timing_mean_abs_ms": [r["timing_mean_abs_ms"] for r in results]},
    }
    return {
        "meta": meta,
        "scores": [np.asarray(r["notes"], dtype=np.float64) for r in results],
        "actions": [r["actions"] for r in results],
    }


def save_demos(path: str | Path, demos: dict) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    meta = {k: v for k, v in demos["meta"].items() if k not in ("format", "version")}  # the header is the file's
    arrays = {"meta": np.array(json.dumps(meta))}
    for i, (s, a) in enumerate(zip(demos["scores"], demos["actions"], strict=True)):
        arrays[f"score_{i}"], arrays[f"actions_{i}"] = s, a
    return FORMAT.save_npz(arrays, path)


def load_demos(path: str | Path, env_options: Mapping[str, Any] | None = None) -> dict:
    """Read a demonstration file; with ``env_options``, refuse one made for other env settings (DemoError)."""
    from blend_rl.paths import resolve_path

    hint = f"make one with `python -m blend_rl.drum.planner_demonstrations --out {path}`"
    p = resolve_path(path)
    if not p.is_file():
        raise DemoError(f"demonstration file {path} does not exist; {hint}")
    f = FORMAT.load_npz(p, fix=hint)  # unreadable, another format or version: one DemoError line
    try:
        meta = {k: v for k, v in json.loads(str(f["meta"])).items() if k not in ("format", "version")}
        n = sum(1 for k in f if k.startswith("score_"))
        scores = [f[f"score_{i}"] for i in range(n)]
        actions = [f[f"actions_{i}"] for i in range(n)]
    except Exception as exc:
        raise DemoError(f"cannot read the demonstration file {p} ({type(exc).__name__}: {exc}); {hint}") from exc
    if env_options is not None:
        want = {k: env_options.get(k) for k in MATCH_KEYS}
        diff = {
            k: (meta["env"].get(k), want[k])
            for k in MATCH_KEYS
            if json.dumps(meta["env"].get(k)) != json.dumps(want[k])
        }
        if diff:
            what = ", ".join(f"{k}: file {a!r}, run {b!r}" for k, (a, b) in diff.items())
            raise DemoError(f"{p} was planned for other env settings ({what}); {hint} and the run's env overrides")
    return {"meta": meta, "scores": scores, "actions": actions, "path": p}


def merge_demos(paths: list[str | Path]) -> dict:
    """One demonstration set from several files planned for the same env settings (e.g. two score generators)."""
    parts = [load_demos(p) for p in paths]
    if not parts:
        raise DemoError("merge needs at least one demonstration file")
    first = parts[0]["meta"]
    for part in parts[1:]:
        meta = part["meta"]
        if (
            json.dumps(meta["env"], sort_keys=True) != json.dumps(first["env"], sort_keys=True)
            or meta["pads"] != first["pads"]
            or meta.get("play_pads") != first.get("play_pads")
        ):
            raise DemoError(
                f"{part['path']} was planned for other env settings than {parts[0]['path']} "
                f"({meta['env']} / {meta['pads']} / play_pads {meta.get('play_pads')} vs {first['env']} "
                f"/ {first['pads']} / play_pads {first.get('play_pads')}); plan both with the same "
                f"overrides and --play-pads"
            )
    meta = {
        "env": first["env"],
        "pads": first["pads"],
        "seed": first["seed"],
        "play_pads": first.get("play_pads"),
        "parts": [
            {
                "file": Path(p["path"]).name,
                "seed": p["meta"]["seed"],
                "scores": len(p["scores"]),
                **({"generator": p["meta"]["generator"]} if "generator" in p["meta"] else {}),
            }
            for p in parts
        ],
        "planner": {k: [v for p in parts for v in p["meta"]["planner"][k]] for k in ("f1", "timing_mean_abs_ms")},
    }
    return {
        "meta": meta,
        "scores": [s for p in parts for s in p["scores"]],
        "actions": [a for p in parts for a in p["actions"]],
    }


def split_overrides(overrides: list[str]) -> tuple[list[str], list[str]]:
    """``(for experiment=drum_sac, for the planner)``: ``algo.*`` configures the planner (experiment=drum_trajopt;
    the policy's algo keys do not shape its demonstrations), everything else the policy's env and generator."""
    planner = [o for o in overrides if o.lstrip("+~").startswith("algo.")]
    return [o for o in overrides if o not in planner], planner


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scores", type=int, default=24, help="random training scores to plan")
    parser.add_argument("--seed", type=int, default=DEMO_SEED, help="seed of the demonstration scores")
    parser.add_argument("--jobs", type=int, default=1, help="worker processes (one score each at a time)")
    parser.add_argument("--out", default=DEFAULT_OUT, help="output .npz")
    parser.add_argument(
        "--play-pads",
        nargs="+",
        default=None,
        metavar="PAD",
        help="subskill demonstrations: play only these pads' notes (the file keeps every note)",
    )
    parser.add_argument(
        "--merge",
        nargs="+",
        default=None,
        metavar="FILE",
        help="instead of planning: concatenate these demonstration files into --out",
    )
    parser.add_argument(
        "overrides",
        nargs="*",
        help="Hydra overrides: env.* of experiment=drum_sac (e.g. env.control_hz=100), algo.* of the "
        "planner, experiment=drum_trajopt (e.g. algo.follow_velocity=false)",
    )
    args = parser.parse_args(argv)
    try:
        return _main(args)
    except DemoError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


def _main(args) -> int:
    if args.merge:
        demos = merge_demos(args.merge)
        path = save_demos(args.out, demos)
        print(f"{len(demos['scores'])} planner demonstrations from {len(args.merge)} files -> {path}")
        return 0
    from hydra import compose, initialize_config_dir
    from hydra.core.config_store import ConfigStore
    from omegaconf import OmegaConf

    from blend_rl.config import register_base_configs
    from blend_rl.drum.config import drumkit_options, register_drum_configs
    from blend_rl.neural.config import register_neural_configs
    from blend_rl.paths import REPO

    cs = ConfigStore.instance()  # blend_rl.schema.register_configs, which sits above this package
    register_base_configs(cs)
    register_neural_configs(cs)
    register_drum_configs(cs)
    env_overrides, planner_overrides = split_overrides(args.overrides)
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
        cfg = compose("config", overrides=["experiment=drum_sac", *env_overrides])
        tcfg = compose("config", overrides=["experiment=drum_trajopt", *planner_overrides])
    t0 = time.perf_counter()
    demos = make_planner_demos(
        drumkit_options(cfg.env),
        OmegaConf.to_container(tcfg.algo, resolve=True),
        n_scores=args.scores,
        seed=args.seed,
        jobs=args.jobs,
        play_pads=args.play_pads,
        progress=lambda m: print(f"[demos] {m}", file=sys.stderr, flush=True),
    )
    path = save_demos(args.out, demos)
    f1 = demos["meta"]["planner"]["f1"]
    print(
        f"{len(f1)} planner demonstrations -> {path} (mean planner F1 {np.mean(f1):.3f}, "
        f"{time.perf_counter() - t0:.0f} s)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
