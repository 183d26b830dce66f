"""A learned drumming policy on held-out scores, side by side with the trajectory optimiser (its peer).

    python bench/drum_policy.py [--run <policy run folder>] [--policy final|best] [--plays 3] [--no-planner]
                                [--generated 32] [--out results.json]

Plays every score of ``data/drum/test_scores/`` (off-grid timing, one-drum runs, alternating triplets, accents,
slow and fast tempi; written by ``data/drum/make_test_scores.py``, never seen in training or validation) and the
example scores in ``data/scores/`` with the policy (default: the shipped one, ``data/drum/policy``) and with
the trajectory optimiser of ``experiment=drum_trajopt`` at the policy's control rate. Prints per score onset F1,
mean |timing error|, velocity error and seconds, then the means and the ratios policy/planner. The policy reads
the score as it plays (one forward pass per 20 ms step); the planner optimises each score for ~15 s first.

``--generated N`` also plays N fresh scores of the training-score generator (drawn from the validation seed + 1:
never a validation score, nor a training score, which come from the run-seeded env stream), one play each, and
prints their means: the figures to choose between runs (seeds, settings) with, so that the held-out scores stay
held out.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
torch.set_num_threads(1)


def velocity_pairs(ev: dict) -> list[tuple[float, float]]:
    """``(note velocity, hit velocity)`` of every matched note of one evaluation (``evaluate_performance``)."""
    return [(float(r["velocity"]), float(r["hit_velocity"])) for r in ev["notes"] if r.get("status") == "hit"]


def velocity_following(pairs: list[tuple[float, float]]) -> float | None:
    """Pearson correlation of hit velocity with note velocity: ~1 when loudness follows the score, ~0 when the
    performer plays every note alike (then a constant would err less than a wrong-scaled dynamic)."""
    v = np.array(pairs, dtype=float).reshape(-1, 2)
    if len(v) < 3 or v[:, 0].std() == 0 or v[:, 1].std() == 0:
        return None
    return float(np.corrcoef(v[:, 0], v[:, 1])[0, 1])


def mean_of(records: list[dict], key: str) -> float | None:
    """Mean of ``record[key]`` over the records that have a value (None where none has)."""
    vals = [r[key] for r in records if r.get(key) is not None]
    return float(np.mean(vals)) if vals else None


def generated_figures(env, policy, n: int) -> dict:
    """Mean figures of one deterministic play each of ``n`` generator scores drawn from the validation seed + 1."""
    from blend_rl.drum.metrics import evaluate_performance
    from blend_rl.drum.policy import VALIDATION_SEED, play_policy, validation_scores

    seed, evs = VALIDATION_SEED + 1, []
    for score in validation_scores(env, n, seed=seed):
        evs.append(evaluate_performance(score, play_policy(env, policy, score, seed=0).hits, pads=env.pad_names))
    f1 = np.array([e["f1"] for e in evs], dtype=float)
    return {
        "scores": len(evs),
        "seed": seed,
        "f1": float(f1.mean()),
        "f1_min": float(f1.min()),
        "below_095": int((f1 < 0.95).sum()),
        "timing_ms": mean_of(evs, "timing_mean_abs_ms"),
        "velocity_error": mean_of(evs, "velocity_error"),
    }


def main(argv=None) -> int:
    from omegaconf import OmegaConf

    from blend_rl.config import load_saved_config
    from blend_rl.drum.config import drumkit_options
    from blend_rl.drum.metrics import evaluate_performance
    from blend_rl.drum.policy import make_drum_env, play_policy, shipped_policy_dir
    from blend_rl.drum.trajopt import DrumSetup, TrajOptSettings, optimise_score
    from blend_rl.envs.drumkit.score import load_score
    from blend_rl.neural.saved_policy import load_policy

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--run", default=None, help="policy run folder (default: the shipped policy)")
    p.add_argument(
        "--policy",
        choices=("final", "best"),
        default="final",
        help="the run's final policy.pt or policy_best.pt (best validation F1 during training)",
    )
    p.add_argument("--plays", type=int, default=3, help="performances per score from seeded start postures")
    p.add_argument("--no-planner", action="store_true", help="skip the trajectory-optimiser peer")
    p.add_argument(
        "--generated",
        type=int,
        default=0,
        metavar="N",
        help="also play N fresh generator scores (one play each): the figures to select runs on",
    )
    p.add_argument("--out", default=None, help="also write the figures as JSON")
    args = p.parse_args(argv)
    plays = max(1, args.plays)

    run = Path(args.run) if args.run else shipped_policy_dir()
    train_cfg = load_saved_config(run / ".hydra" / "config.yaml")  # data: its resolvers are never evaluated
    options = drumkit_options(train_cfg.env)
    from blend_rl.neural.saved_policy import BEST_POLICY_FILE, POLICY_FILE

    file = BEST_POLICY_FILE if args.policy == "best" else POLICY_FILE
    policy = load_policy(run, filename=file)
    env = make_drum_env(options)
    files = sorted((REPO / "data" / "drum" / "test_scores").glob("*.mid"))
    files += sorted((REPO / "data" / "scores").glob("*.mid"))  # the README's example scores
    planner = None
    if not args.no_planner:
        from hydra import compose, initialize_config_dir

        from blend_rl.schema import register_configs

        register_configs()
        with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
            tcfg = compose("config", overrides=["experiment=drum_trajopt"])
        planner = (
            DrumSetup({**options, "action_mode": "delta"}),
            TrajOptSettings.from_mapping(OmegaConf.to_container(tcfg.algo, resolve=True)),
        )
    rows = []
    vel_pairs = {"policy": [], "planner": []}  # pooled: most scores hold one velocity (no correlation of their own)
    print(f"policy: {run}/{file} ({policy.frames} training frames), {plays} plays per score")
    print(
        f"{'score':<30}{'notes':>6}{'F1':>7}{'min F1':>8}{'|dt| ms':>9}{'dt ms':>7}{'vel err':>9}{'s':>7}"
        + (f"{'plan F1':>9}{'plan ms':>9}{'plan s':>8}" if planner else "")
    )
    for f in files:
        score = load_score(f, note_map=options.get("note_map"), kit_pads=env.pad_names, min_gap_s=options["min_gap_s"])
        evs, secs = [], 0.0
        for seed in range(plays):
            t0 = time.perf_counter()
            perf = play_policy(env, policy, score, seed=seed)  # seeded start posture: play s repeats exactly
            secs += (time.perf_counter() - t0) / plays
            evs.append(evaluate_performance(score, perf.hits, pads=env.pad_names))
            vel_pairs["policy"] += velocity_pairs(evs[-1])

        row = {
            "score": f.stem,
            "notes": len(score.notes),
            "f1": mean_of(evs, "f1"),
            "f1_min": min(e["f1"] for e in evs),
            "timing_ms": mean_of(evs, "timing_mean_abs_ms"),
            "timing_signed_ms": mean_of(evs, "timing_signed_mean_ms"),
            "velocity_error": mean_of(evs, "velocity_error"),
            "seconds": secs,
            # per pad (pads with notes in this score): tells a per-pad sub-policy's own pad from the other
            "f1_per_pad": {
                pad: float(np.mean([e["per_pad"][pad]["f1"] for e in evs]))
                for pad in env.pad_names
                if any(n.pad == pad for n in score.notes)
            },
        }
        if planner:
            t0 = time.perf_counter()
            res = optimise_score(planner[0], score, planner[1])
            pev = evaluate_performance(score, res.performance.hits, pads=planner[0].pads)
            row.update(
                planner_f1=pev["f1"],
                planner_timing_ms=pev["timing_mean_abs_ms"],
                planner_velocity_error=pev["velocity_error"],
                planner_seconds=time.perf_counter() - t0,
            )
            vel_pairs["planner"] += velocity_pairs(pev)
        rows.append(row)

        def ms(v):
            return "n/a" if v is None else f"{v:.1f}"

        line = (
            f"{f.stem:<30}{row['notes']:>6}{row['f1']:>7.3f}{row['f1_min']:>8.3f}{ms(row['timing_ms']):>9}"
            f"{ms(row['timing_signed_ms']):>7}{ms(row['velocity_error']):>9}{secs:>7.1f}"
        )
        if planner:
            line += f"{row['planner_f1']:>9.3f}{ms(row['planner_timing_ms']):>9}{row['planner_seconds']:>8.1f}"
        print(line, flush=True)

    summary = {
        k: mean_of(rows, k)
        for k in (
            "f1",
            "timing_ms",
            "timing_signed_ms",
            "velocity_error",
            "seconds",
            "planner_f1",
            "planner_timing_ms",
            "planner_velocity_error",
            "planner_seconds",
        )
    }
    summary["velocity_following"] = {who: velocity_following(pairs) for who, pairs in vel_pairs.items() if pairs}
    summary["f1_per_pad"] = {
        pad: float(np.mean([r["f1_per_pad"][pad] for r in rows if pad in r["f1_per_pad"]]))
        for pad in env.pad_names
        if any(pad in r["f1_per_pad"] for r in rows)
    }

    def fmt(v, spec=".1f"):
        return "n/a" if v is None else format(v, spec)

    print(
        f"\npolicy mean: F1 {summary['f1']:.3f}, |timing error| {fmt(summary['timing_ms'])} ms (signed "
        f"{fmt(summary['timing_signed_ms'])} ms), velocity error "
        f"{fmt(summary['velocity_error'])}, {summary['seconds']:.2f} s per score"
    )
    print(
        "policy F1 per pad (scores with notes on it): "
        + ", ".join(f"{pad} {v:.3f}" for pad, v in summary["f1_per_pad"].items())
    )
    if planner:
        print(
            f"planner mean: F1 {summary['planner_f1']:.3f}, |timing error| {fmt(summary['planner_timing_ms'])} ms, "
            f"velocity error {fmt(summary['planner_velocity_error'])}, {summary['planner_seconds']:.1f} s per score"
        )
        print(f"policy/planner F1 ratio: {summary['f1'] / max(summary['planner_f1'], 1e-9):.3f}")
        print(f"planner/policy seconds per score: {summary['planner_seconds'] / summary['seconds']:.1f}")
    print(
        "velocity following, correlation of hit with note velocity over all matched notes: "
        + ", ".join(f"{who} {fmt(r, '.2f')}" for who, r in summary["velocity_following"].items())
    )
    if args.generated > 0:
        summary["generated"] = generated_figures(env, policy, args.generated)
        g = summary["generated"]
        print(
            f"{g['scores']} generated scores (seed {g['seed']}): F1 {g['f1']:.3f} (min {g['f1_min']:.2f}, "
            f"{g['below_095']} below 0.95), |timing error| {fmt(g['timing_ms'])} ms, velocity error "
            f"{fmt(g['velocity_error'])}"
        )
    if args.out:
        Path(args.out).write_text(json.dumps({"run": str(run), "rows": rows, "summary": summary}, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
