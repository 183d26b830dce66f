"""The resume rule: which keys a resumed run may change, and a run's saved config read back as data.

``resume=<run>`` continues a run with its own saved config; only the budget (:data:`BUDGET_KEYS`) and what does
not shape learning (:data:`FREE_KEYS`) may differ (:func:`config_differences`). :func:`blend_rl.run.resume_config`
applies it to a session; a nested run of a blend experiment (:mod:`blend_rl.experiments.neural_blend`) applies it
to decide whether a finished nested run can be reused. Base layer: imports only other base modules.
"""

from __future__ import annotations

from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from blend_rl import run_folder as rf
from blend_rl.config import upgrade_saved_config
from blend_rl.errors import BlendError

__all__ = [
    "BUDGET_KEYS",
    "FREE_KEYS",
    "config_differences",
    "free_key",
    "load_saved_config",
    "saved_config_path",
]

#: Keys a resumed run may change: the budget ...
BUDGET_KEYS = ("algo.frames", "algo.steps", "algo.iterations", "algo.subpolicy_frames", "algo.subpolicy_steps")
#: ... and what does not shape learning (display, hardware, logging, evaluation and checkpoint intervals).
FREE_KEYS = (
    "resume",
    "overwrite",
    "progress",
    "threads",
    "device",
    "logger",
    "checkpoint",
    "algo.eval_every",
    "algo.log_every",
    "algo.eval_episodes",
    "hydra",
)


def free_key(key: str) -> bool:
    """Whether a resumed run may change ``key`` (dotted)."""
    return key in BUDGET_KEYS or any(key == f or key.startswith(f + ".") for f in FREE_KEYS)


def saved_config_path(run_dir: Path) -> Path:
    """The newest saved config of a run: its last resumed session's, else the first session's."""
    hydra = run_dir / rf.HYDRA_DIR
    sessions = sorted(
        hydra.glob("resume_*/config.yaml"),
        key=lambda p: int(p.parent.name.split("_")[1]) if p.parent.name.split("_")[1].isdigit() else 0,
    )
    return sessions[-1] if sessions else hydra / "config.yaml"


def load_saved_config(run_dir: str | Path) -> DictConfig:
    """A run's saved config, read as data: ``${...}`` in the file stay literal strings (no resolver runs)."""
    import yaml

    path = saved_config_path(Path(run_dir))
    try:
        data = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise BlendError(
            f"resume={run_dir}: no {path.relative_to(run_dir)} there, so it is not a run folder of "
            f"train.py (every run writes its config there); give the folder that train.py printed as "
            f"`run folder:`"
        ) from None
    except (OSError, yaml.YAMLError) as exc:
        raise BlendError(f"resume={run_dir}: cannot read {path} ({type(exc).__name__}: {exc})") from exc
    if not isinstance(data, dict):
        raise BlendError(f"resume={run_dir}: {path} is not a config mapping")
    data = upgrade_saved_config(data)  # keys renamed since the run saved its config (experiment_name -> runner)

    def literal(x):
        if isinstance(x, dict):
            return {k: literal(v) for k, v in x.items()}
        if isinstance(x, list):
            return [literal(v) for v in x]
        return x.replace("${", "\\${") if isinstance(x, str) else x

    return OmegaConf.create(literal(data))


def _leaves(x, prefix: str) -> dict:
    if isinstance(x, dict):
        out = {}
        for k, v in x.items():
            out.update(_leaves(v, f"{prefix}.{k}" if prefix else str(k)))
        return out if out or not prefix else {prefix: {}}
    return {prefix: x}


def _select(x, path: str):
    for part in [p for p in path.split(".") if p]:
        if not isinstance(x, dict) or part not in x:
            return None
        x = x[part]
    return x


def config_differences(saved: dict, current: dict, paths=("",)) -> list[tuple[str, object, object]]:
    """``(key, saved value, current value)`` for every key below ``paths`` that differs and shapes learning."""
    out, seen = [], set()
    for path in paths:
        s, c = _leaves(_select(saved, path), path), _leaves(_select(current, path), path)
        for key in list(s) + [k for k in c if k not in s]:
            if key in seen or free_key(key):
                continue
            seen.add(key)
            if s.get(key) != c.get(key):
                out.append((key, s.get(key), c.get(key)))
    return out
