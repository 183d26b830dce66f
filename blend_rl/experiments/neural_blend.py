"""``experiment=taxi_blend_neural`` / ``experiment=pusher_blend``: the whole blending pipeline with neural learners.

One Hydra job (one seed) does what the Taxi experiment does, with the neural loop:

1. one sub-policy per sub-reward of ``env.subrewards`` (``env.subreward=<name>``), plus one on the zero reward when
   ``value_corrected`` is among the modes, each in ``<run>/subpolicies/<name>/`` (with demonstrations: the run's
   ``algo.demos``, or ``<algo.subpolicy_demos>_<name>.npz`` of its own for each ``env.subrewards`` sub-policy);
2. one composite learner per mode of ``shaping.modes`` in ``<run>/modes/<mode>/``, shaped by the frozen
   sub-policies (``value``, ``value_corrected``, ``log_policy``, ``advantage``), warm-started from their summed
   critics (``q_init``) or their GPI task values (``gpi_init``), from scratch (``none``), or zero-shot (``q_sum``,
   ``max_q``, ``gpi``);
3. ``<run>/metrics.json`` gathers every mode (the report reads it like a Taxi run) plus each nested run's folder;
   ``<run>/curves.csv`` holds every mode's evaluation curve.

Every nested run is an ordinary neural run with its own checkpoints. Re-running with ``resume=<run>`` reuses the
finished ones whose saved config matches (a longer budget resumes them), and resumes the interrupted one from its
latest checkpoint, so a crash loses at most the work since that checkpoint. SIGTERM / Ctrl-C during a nested run
checkpoints it and stops the whole job (no further nested run starts); ``metrics.json`` then has ``status:
preempted`` and ``runs_status``, the status of every nested run.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

from omegaconf import DictConfig, OmegaConf, open_dict

from blend_rl.experiments.neural import run_neural
from blend_rl.run_folder import stop_requested, write_results
from blend_rl.shaping.factory import NEURAL_MODES, WARM_STARTS
from blend_rl.shaping.modes import CORRECTABLE, WEIGHTED, zero_shot_modes
from blend_rl.shaping.potentials import check_fade, check_weights

log = logging.getLogger(__name__)


def _finished(folder: Path) -> dict | None:
    """The ``metrics.json`` of the run in ``folder`` if that run completed, else None."""
    metrics_file = folder / "metrics.json"
    done = json.loads(metrics_file.read_text()) if metrics_file.is_file() else {}
    return done if done.get("status") == "completed" else None


def _child(cfg: DictConfig, folder: Path, **changes) -> dict:
    """Run (or reuse, or resume) one nested neural run in ``folder``.

    A finished run there is reused only when its saved config matches (``ValueError`` naming the differences
    otherwise); one finished at a smaller budget than this one's is resumed to it."""
    from blend_rl.resume import config_differences, load_saved_config

    sub = cfg.copy()
    with open_dict(sub):
        sub.runner = "neural"
        sub.resume = None
        for key, value in changes.items():
            OmegaConf.update(sub, key, value, force_add=True)
    if (folder / ".hydra" / "config.yaml").is_file():
        saved = OmegaConf.to_container(load_saved_config(folder), resolve=True)
        diff = config_differences(saved, OmegaConf.to_container(sub, resolve=True))
        if diff:
            shown = "; ".join(f"{k}: {a!r} there, {b!r} here" for k, a, b in diff[:6])
            raise ValueError(
                f"the nested run {folder} was trained with other settings ({shown}); resume the blend "
                f"run with its own options (resume=<run> alone), or start a new one in another folder"
            )
    done = _finished(folder)
    if done is not None and int(done.get("frames", 0)) >= int(sub.algo.frames):
        log.info("reusing the finished run %s", folder)
        return done
    with open_dict(sub):
        sub.resume = (
            str(folder) if (folder / "checkpoints").is_dir() and any((folder / "checkpoints").iterdir()) else None
        )
    return run_neural(sub, folder)


def _finished_subpolicy(folder: Path, cfg: DictConfig) -> dict:
    """The ``metrics.json`` of a finished sub-policy run that ``shaping.subpolicies_from=<blend run>`` reuses."""
    done = _finished(folder)
    if done is None:
        raise ValueError(
            f"{folder} holds no finished sub-policy run (shaping.subpolicies_from={cfg.shaping.subpolicies_from}); "
            f"produce it with: python train.py experiment=<this experiment> seed=<s> "
            f"hydra.run.dir={folder.parent.parent} (or leave shaping.subpolicies_from null to train the sub-policies "
            f"in this run)"
        )
    return done


def run_neural_blend(cfg: DictConfig, run_dir: str | Path) -> dict:
    """Sub-policies, then every mode, for one seed; returns the combined ``metrics.json``."""
    run_dir = Path(cfg.resume) if cfg.get("resume") else Path(run_dir)
    modes = list(cfg.shaping.modes)
    unsupported = [m for m in modes if m not in ("none", *NEURAL_MODES, *zero_shot_modes("neural"))]
    if unsupported:
        raise ValueError(
            f"shaping.modes {unsupported} are not available for neural blending; use any of "
            f"{['none', *NEURAL_MODES, *zero_shot_modes('neural')]}"
        )
    fade = cfg.shaping.get("prior_fade")
    if fade is not None and not any(m in WARM_STARTS for m in modes):
        raise ValueError(
            f"shaping.prior_fade={fade} fades the warm starts {list(WARM_STARTS)}, which shaping.modes={modes} "
            f"does not run: add one, or drop shaping.prior_fade (null)"
        )
    names = list(cfg.env.subrewards or {})
    # shaping.weights / scale_fade: the potentials' (value, value_corrected); the other modes run without them
    weights, scale_fade = (
        OmegaConf.to_container(v) if OmegaConf.is_config(v) else v
        for v in (cfg.shaping.get("weights"), cfg.shaping.get("scale_fade"))
    )
    for key, value in (("weights", weights), ("scale_fade", scale_fade)):
        if value is not None and not any(m in WEIGHTED for m in modes):
            raise ValueError(
                f"shaping.{key}={list(value)} applies to the potentials {list(WEIGHTED)}, which shaping.modes="
                f"{modes} does not run: add one, or drop shaping.{key} (null)"
            )
    check_weights(weights, len(names))
    check_fade(scale_fade)
    needs_subs = any(m != "none" for m in modes)
    if needs_subs and not names:
        raise ValueError(f"env {cfg.env.name} defines no env.subrewards to train sub-policies on")
    # entropy_correction: q_init / q_sum's prior sum_i Q_i - (n-1) Q_0 (the other modes run without it); Q_0 is the
    # zero-reward sub-policy's, which value_corrected reads too
    correct = bool(cfg.shaping.get("entropy_correction"))
    if correct and not any(m in CORRECTABLE for m in modes):
        raise ValueError(
            f"shaping.entropy_correction=true corrects the priors of {list(CORRECTABLE)}, which shaping.modes="
            f"{modes} does not run: add one, or drop shaping.entropy_correction (false)"
        )
    needs_zero = "value_corrected" in modes or (correct and any(m in CORRECTABLE for m in modes))
    wanted = (names + (["zero"] if needs_zero else [])) if needs_subs else []
    sub_frames = int(cfg.algo.get("subpolicy_frames") or cfg.algo.frames)
    sub_demos = cfg.algo.get("subpolicy_demos")  # a path prefix: sub-policy <name> imitates <prefix>_<name>.npz
    source = cfg.shaping.get("subpolicies_from")
    if cfg.shaping.get("subpolicies") is not None:
        raise ValueError(
            f"shaping.subpolicies={cfg.shaping.subpolicies}: a blend experiment trains its own sub-policies or "
            f"reuses those of another blend run: shaping.subpolicies_from=<blend run or stage-1 folder> (null = "
            f"train them here)"
        )
    if source is not None and not isinstance(source, str):
        raise ValueError(
            f"shaping.subpolicies_from={source!r}: one run folder (a blend run or a stage-1 sweep folder) whose "
            f"trained sub-policies to reuse (null = train them here)"
        )
    if sub_demos and needs_subs and not source:  # fail before hours of training
        from blend_rl.paths import resolve_path

        missing = [n for n in names if not resolve_path(f"{sub_demos}_{n}.npz").is_file()]
        if missing:
            raise ValueError(
                f"algo.subpolicy_demos={sub_demos}: no demonstration file {[f'{sub_demos}_{n}.npz' for n in missing]} "
                f"for sub-policies {missing}; plan them, e.g. for a drum pad: "
                f"python -m blend_rl.drum.planner_demonstrations --play-pads {missing[0]} "
                f"--out {sub_demos}_{missing[0]}.npz (or set algo.subpolicy_demos=null)"
            )
    sub_root = Path(source) / "subpolicies" if source else run_dir / "subpolicies"
    subs, status = {}, {}
    for name in wanted:
        if stop_requested():
            break
        if source:
            subs[name] = _finished_subpolicy(sub_root / name, cfg)
        else:
            # a subskill imitates its own demonstrations (e.g. the planner playing one pad's notes only)
            demos = {"algo.demos": f"{sub_demos}_{name}.npz"} if sub_demos and name != "zero" else {}
            subs[name] = _child(
                cfg,
                sub_root / name,
                **{
                    "env.subreward": name,
                    "shaping.modes": ["none"],
                    "shaping.subpolicies": None,
                    "shaping.subpolicies_from": None,
                    "shaping.prior_fade": None,
                    "shaping.weights": None,
                    "shaping.scale_fade": None,
                    "shaping.entropy_correction": False,
                    "algo.frames": sub_frames,
                    **demos,
                },
            )
            status[f"subpolicies/{name}"] = subs[name].get("status", "completed")
    sub_dirs = [str(sub_root / n) for n in names]
    results = {}
    for mode in modes:
        if stop_requested() or any(v != "completed" for v in status.values()):
            break  # SIGTERM / Ctrl-C: the nested run under way has checkpointed; the job stops here
        changes = {
            "env.subreward": None,
            "shaping.modes": [mode],
            "shaping.subpolicies": sub_dirs,
            "shaping.subpolicies_from": None,
            "shaping.prior_fade": fade if mode in WARM_STARTS else None,  # it fades the warm starts only
            "shaping.weights": weights if mode in WEIGHTED else None,  # and these weigh / fade the potentials
            "shaping.scale_fade": scale_fade if mode in WEIGHTED else None,
            "shaping.entropy_correction": correct and mode in CORRECTABLE,
        }
        if mode == "value_corrected" or (correct and mode in CORRECTABLE):
            changes["shaping.zero_reward"] = str(sub_root / "zero")
        results[mode] = _child(cfg, run_dir / "modes" / mode, **changes)
        status[f"modes/{mode}"] = results[mode].get("status", "completed")
    finished = {m: r for m, r in results.items() if r.get("status", "completed") == "completed"}
    complete = len(finished) == len(modes) and all(v == "completed" for v in status.values())
    for name in wanted:
        status.setdefault(f"subpolicies/{name}", "not started")
    for mode in modes:
        status.setdefault(f"modes/{mode}", "not started")
    metrics = {
        "algo": cfg.algo.name,
        "env": cfg.env.name,
        "seed": int(cfg.seed),
        "x_unit": "frames",
        "optimal_return": None,
        "budget": int(cfg.algo.frames),
        "subpolicies": {
            "source": f"reused from {source}" if source else "trained",
            "algo": cfg.algo.name,
            # frames each sub-policy was trained for, from their own metrics when reused
            "steps": max((int(m.get("frames", sub_frames)) for m in subs.values()), default=sub_frames),
            "names": names,
            "runs": {n: str(sub_root / n) for n in subs},
        },
        "runs": {m: str(run_dir / "modes" / m) for m in modes},
        "status": "completed" if complete else "preempted",
        "runs_status": status,  # every nested run: completed, preempted (checkpointed), or not started
        "modes": {m: r["modes"][m] for m, r in finished.items()},
    }
    curves = {}
    for mode, r in finished.items():
        if r.get("zero_shot"):  # flat: the baseline does not learn (gpi: from the frames its critics cost)
            start = int(r["evals"][0]["frames"]) if r.get("evals") else 0
            final = r["modes"][mode]["final_return"]
            curves[mode] = [(start, final), (int(cfg.algo.frames), final)]
        else:
            curves[mode] = [(e["frames"], e["return"]) for e in r["evals"]]
    write_results(run_dir, metrics, curves)
    if not complete:
        log.warning(
            "stopped: %s; continue with resume=%s",
            ", ".join(f"{k} {v}" for k, v in status.items() if v != "completed"),
            run_dir,
        )
    return metrics


def summary_table(metrics: dict) -> str:
    """One line per mode: final and best evaluation return, AUC."""
    drum = any("final_f1" in e for e in metrics["modes"].values())
    head = f"{'mode':<16}{'final':>11}{'best':>11}{'AUC':>11}"
    if drum:
        head += f"{'F1':>7}{'|dt| ms':>9}{'frames to F1 0.9':>18}"
    lines = [
        f"{metrics['algo']} blending on {metrics['env']} (seed {metrics['seed']}), sub-policies "
        f"{metrics['subpolicies']['names']} ({metrics['subpolicies']['steps']} frames each, not counted)",
        head,
    ]
    for mode, e in metrics["modes"].items():
        row = f"{mode:<16}{e['final_return']:>11.2f}{e['best_return']:>11.2f}{e['auc']:>11.2f}"
        if drum:
            dt = e.get("final_timing_mean_abs_ms")
            reach = e.get("frames_to_f1_0.9")
            row += (
                f"{e.get('final_f1', float('nan')):>7.3f}{'n/a' if dt is None else f'{dt:.1f}':>9}"
                f"{'never' if reach is None else reach:>18}"
            )
        lines.append(row)
    if metrics.get("status") == "preempted":
        lines.append(
            "stopped before the end: "
            + ", ".join(f"{k} {v}" for k, v in metrics["runs_status"].items() if v != "completed")
        )
    return "\n".join(lines)
