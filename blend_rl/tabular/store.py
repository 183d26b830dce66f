"""Saving and loading what a tabular run trained: sub-policy and composite Q-tables.

Files are plain ``torch.save`` dicts of tensors and primitive values with a versioned header, written and read
through :class:`blend_rl.versioned.FileFormat` (atomic writes; ``weights_only=True`` reads: no code is ever
unpickled). A later run reuses sub-policies by pointing ``shaping.subpolicies`` at the run folder.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

from torch import Tensor

from blend_rl.versioned import FileFormat

SUBPOLICY_FILE = "subpolicies.pt"
COMPOSITE_FILE = "composite.pt"
PRODUCE_HINT = "python train.py experiment=taxi_blend"


class SubPolicyError(ValueError):
    """A sub-policy folder is missing, unreadable or does not fit the current env."""


SUBPOLICY_FORMAT = FileFormat(
    "blend_rl.tabular_subpolicies",
    1,
    what="tabular sub-policies",
    fix=f"train them again with `{PRODUCE_HINT}` (its run folder holds {SUBPOLICY_FILE})",
    error=SubPolicyError,
)
COMPOSITE_FORMAT = FileFormat(
    "blend_rl.tabular_composite",
    1,
    what="tabular composite Q-tables",
    fix=f"train them again with `{PRODUCE_HINT}` (its run folder holds {COMPOSITE_FILE})",
)


@dataclass
class SubPolicies:
    """Soft Q-tables of sub-policies trained on the named sub-rewards, plus the zero-reward table ``zero_q``."""

    names: list[str]
    q: Tensor  # (n, S, A)
    zero_q: Tensor  # (S, A): soft values of the zero reward, for value_corrected
    alpha: float
    gamma: float
    algo: str
    steps: int  # env steps (or iterations) spent on each sub-policy
    env: dict  # the env config and model signature they were trained on
    # (n, n + 1, S, A): sub-policy i evaluated on sub-reward j (plain), then its entropy term (for gpi); None: absent
    evals: Tensor | None = None
    start: str = "env"  # where their training episodes started: env (the env's distribution) or uniform

    def save(self, run_dir: str | Path) -> Path:
        path = Path(run_dir) / SUBPOLICY_FILE
        data = {
            "names": list(self.names),
            "q": self.q.cpu(),
            "zero_q": self.zero_q.cpu(),
            "alpha": self.alpha,
            "gamma": self.gamma,
            "algo": self.algo,
            "steps": int(self.steps),
            "env": self.env,
            "start": self.start,
        }
        if self.evals is not None:
            data["evals"] = self.evals.cpu()
        return SUBPOLICY_FORMAT.save(data, path)


def _digest(*tensors: Tensor) -> str:
    h = hashlib.sha256()
    for t in tensors:
        t = t.detach().cpu().contiguous()
        h.update(str((tuple(t.shape), t.dtype)).encode())
        h.update(t.numpy().tobytes())
    return h.hexdigest()[:16]


def subpolicy_signature(model, split) -> dict:
    """What sub-policies' Q-tables depend on, to check that saved ones fit a run.

    The model's sizes and time limit (:meth:`TabularModel.signature`), a fingerprint of its transition model
    (successor states, probabilities, terminals, start distribution: deterministic vs noisy dynamics), one of each
    reward term's values (``env.wall_penalty`` changes the ``wall`` term) and the sub-reward weights
    (``env.subrewards``).
    """
    sig = dict(model.signature())
    sig["transitions"] = _digest(model.next_state, model.prob, model.terminated, model.start)
    sig["term_values"] = {name: _digest(t) for name, t in model.terms.items()}
    sig["subrewards"] = {n: dict(sorted(w.items())) for n, w in split.weights.items()}
    return sig


def _flat_env(d: dict, prefix: str = "env") -> dict:
    out = {}
    for k, v in (d or {}).items():
        if isinstance(v, dict):
            out.update(_flat_env(v, f"{prefix}.{k}"))
        else:
            out[f"{prefix}.{k}"] = v
    return out


def _config_differences(saved: dict | None, current: dict | None, skip: tuple = ("env.name",)) -> str:
    """``env.wall_penalty -100.0 there, -1.0 here; ...`` between two env configs (empty when unknown or equal)."""
    if not saved or not current:
        return ""
    a, b = _flat_env(saved), _flat_env(current)
    diffs = [
        f"{k} {a.get(k)} there, {b.get(k)} here"
        for k in sorted(set(a) | set(b))
        if a.get(k) != b.get(k) and k not in skip and not k.startswith("env.subrewards.")
    ]
    return "; ".join(diffs)


def signature_problems(
    saved: dict, current: dict, saved_env: dict | None = None, current_env: dict | None = None
) -> list[str]:
    """Each way the saved sub-policies' env differs from this run's, named (empty: they fit)."""
    problems = []
    if "transitions" not in saved:
        return [
            f"they carry no fingerprint of their env's dynamics and reward (saved by an older blend_rl, "
            f"signature {saved}), so they cannot be checked against this env: retrain them"
        ]
    sizes = [
        f"{k} {saved.get(k)} there, {current.get(k)} here"
        for k in ("n_states", "n_actions", "terms", "time_limit")
        if saved.get(k) != current.get(k)
    ]
    if sizes:
        problems.append("their env has another shape (" + "; ".join(sizes) + ")")
    config = _config_differences(saved_env, current_env)
    named = f" ({config})" if config else ""
    if saved.get("transitions") != current.get("transitions") and not sizes:
        problems.append(
            f"they were trained on other dynamics: the transition model differs{named} (e.g. noisy "
            f"vs deterministic Taxi: env.rainy_probability)"
        )
    saved_terms, terms = saved.get("term_values", {}), current.get("term_values", {})
    other = [t for t in terms if t in saved_terms and saved_terms[t] != terms[t]]
    if other:
        problems.append(f"they were trained on another reward: reward term(s) {other} take other values{named}")
    if saved.get("subrewards") != current.get("subrewards"):
        a, b = saved.get("subrewards") or {}, current.get("subrewards") or {}
        diffs = [
            f"{n}.{t} {a.get(n, {}).get(t)} there, {b.get(n, {}).get(t)} here"
            for n in sorted(set(a) | set(b))
            for t in sorted(set(a.get(n, {})) | set(b.get(n, {})))
            if a.get(n, {}).get(t) != b.get(n, {}).get(t)
        ]
        if diffs:
            problems.append(
                "their sub-rewards weigh the reward terms differently (env.subrewards: " + "; ".join(diffs) + ")"
            )
    return problems


def load_subpolicies(
    run_dir: str | Path,
    *,
    names: list[str],
    signature: dict,
    alpha: float,
    gamma: float,
    env_config: dict | None = None,
) -> SubPolicies:
    """Load sub-policies from a run folder and check they fit the current env and algorithm.

    ``signature`` is :func:`subpolicy_signature` of this run's model and split; ``env_config`` (this run's
    ``env`` config, resolved) lets a refusal name the config keys that differ.

    Raises:
        SubPolicyError: naming the folder, each difference and the command that produces a compatible one.
    """
    run_dir = Path(run_dir)
    hint = (
        f"Produce one with `{PRODUCE_HINT} env=<same env>` (its run folder holds {SUBPOLICY_FILE}), or set "
        f"shaping.subpolicies=null to train the sub-policies in this run."
    )
    if not run_dir.is_dir():
        raise SubPolicyError(f"sub-policy folder {run_dir} does not exist. {hint}")
    path = run_dir / SUBPOLICY_FILE
    if not path.is_file():
        raise SubPolicyError(f"{run_dir} holds no {SUBPOLICY_FILE}, so it is not a tabular sub-policy run. {hint}")
    data = SUBPOLICY_FORMAT.load(path, fix=hint)  # unreadable, another format or version: one SubPolicyError line
    problems = []
    if list(data["names"]) != list(names):
        problems.append(f"its sub-rewards are {data['names']}, this run's env.subrewards are {names}")
    else:
        problems += signature_problems(
            data["env"].get("signature", {}), signature, data["env"].get("config"), env_config
        )
    if abs(data["alpha"] - alpha) > 1e-12 or abs(data["gamma"] - gamma) > 1e-12:
        problems.append(
            f"it was trained with alpha={data['alpha']}, gamma={data['gamma']}; this run uses "
            f"alpha={alpha}, gamma={gamma} (soft values and log-policies depend on both)"
        )
    if problems:
        raise SubPolicyError(f"sub-policies in {run_dir} do not fit this run: " + "; ".join(problems) + f". {hint}")
    return SubPolicies(
        names=list(data["names"]),
        q=data["q"].double(),
        zero_q=data["zero_q"].double(),
        alpha=data["alpha"],
        gamma=data["gamma"],
        algo=data["algo"],
        steps=data["steps"],
        env=data["env"],
        evals=data["evals"].double() if data.get("evals") is not None else None,
        start=data.get("start", "env"),
    )


def save_composite(run_dir: str | Path, modes: list[str], q: Tensor) -> Path:
    """Save the final composite Q-tables, one per learning mode."""
    path = Path(run_dir) / COMPOSITE_FILE
    return COMPOSITE_FORMAT.save({"modes": list(modes), "q": q.cpu()}, path)


def load_composite(run_dir: str | Path) -> dict[str, Tensor]:
    """``{mode: (S, A) Q-table}`` saved by :func:`save_composite`."""
    path = Path(run_dir) / COMPOSITE_FILE
    data = COMPOSITE_FORMAT.load(path)
    return dict(zip(data["modes"], data["q"]))
