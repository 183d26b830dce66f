"""Saving and loading what a tabular run trained: sub-policy and composite Q-tables.

Files are plain ``torch.save`` dicts of tensors and primitive values, read back with ``weights_only=True`` (no code
is ever unpickled). A later run reuses sub-policies by pointing ``shaping.subpolicies`` at the run folder.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import torch
from torch import Tensor

SUBPOLICY_FILE = "subpolicies.pt"
COMPOSITE_FILE = "composite.pt"
SUBPOLICY_FORMAT = "blend_rl.tabular_subpolicies.v1"
COMPOSITE_FORMAT = "blend_rl.tabular_composite.v1"
PRODUCE_HINT = "python train.py experiment=taxi_blend"


class SubPolicyError(ValueError):
    """A sub-policy folder is missing, unreadable or does not fit the current env."""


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
        data = {"format": SUBPOLICY_FORMAT, "names": list(self.names), "q": self.q.cpu(),
                "zero_q": self.zero_q.cpu(), "alpha": self.alpha, "gamma": self.gamma, "algo": self.algo,
                "steps": int(self.steps), "env": self.env, "start": self.start}
        if self.evals is not None:
            data["evals"] = self.evals.cpu()
        tmp = path.with_name(path.name + ".tmp")
        torch.save(data, tmp)
        tmp.replace(path)  # atomic: a crash never leaves a half-written file
        return path


def load_subpolicies(run_dir: str | Path, *, names: list[str], signature: dict, alpha: float,
                     gamma: float) -> SubPolicies:
    """Load sub-policies from a run folder and check they fit the current env and algorithm.

    Raises:
        SubPolicyError: naming the folder and the command that produces a compatible one.
    """
    run_dir = Path(run_dir)
    hint = (f"Produce one with `{PRODUCE_HINT} env=<same env>` (its run folder holds {SUBPOLICY_FILE}), or set "
            f"shaping.subpolicies=null to train the sub-policies in this run.")
    if not run_dir.is_dir():
        raise SubPolicyError(f"sub-policy folder {run_dir} does not exist. {hint}")
    path = run_dir / SUBPOLICY_FILE
    if not path.is_file():
        raise SubPolicyError(f"{run_dir} holds no {SUBPOLICY_FILE}, so it is not a tabular sub-policy run. {hint}")
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # truncated file, not a torch file, or a pickle with code in it
        raise SubPolicyError(f"cannot read {path} ({type(exc).__name__}: {exc}). {hint}") from exc
    if not isinstance(data, dict) or data.get("format") != SUBPOLICY_FORMAT:
        raise SubPolicyError(f"{path} is not a {SUBPOLICY_FORMAT} file. {hint}")
    problems = []
    if list(data["names"]) != list(names):
        problems.append(f"its sub-rewards are {data['names']}, this run's env.subrewards are {names}")
    saved_sig = data["env"].get("signature", {})
    if saved_sig != signature:
        problems.append(f"it was trained on an env with {saved_sig}, this env has {signature}")
    if abs(data["alpha"] - alpha) > 1e-12 or abs(data["gamma"] - gamma) > 1e-12:
        problems.append(f"it was trained with alpha={data['alpha']}, gamma={data['gamma']}; this run uses "
                        f"alpha={alpha}, gamma={gamma} (soft values and log-policies depend on both)")
    if problems:
        raise SubPolicyError(f"sub-policies in {run_dir} do not fit this run: " + "; ".join(problems) + f". {hint}")
    return SubPolicies(names=list(data["names"]), q=data["q"].double(), zero_q=data["zero_q"].double(),
                       alpha=data["alpha"], gamma=data["gamma"], algo=data["algo"], steps=data["steps"],
                       env=data["env"], evals=data["evals"].double() if data.get("evals") is not None else None,
                       start=data.get("start", "env"))


def save_composite(run_dir: str | Path, modes: list[str], q: Tensor) -> Path:
    """Save the final composite Q-tables, one per learning mode."""
    path = Path(run_dir) / COMPOSITE_FILE
    torch.save({"format": COMPOSITE_FORMAT, "modes": list(modes), "q": q.cpu()}, path)
    return path


def load_composite(run_dir: str | Path) -> dict[str, Tensor]:
    """``{mode: (S, A) Q-table}`` saved by :func:`save_composite`."""
    path = Path(run_dir) / COMPOSITE_FILE
    data = torch.load(path, map_location="cpu", weights_only=True)
    if data.get("format") != COMPOSITE_FORMAT:
        raise ValueError(f"{path} is not a {COMPOSITE_FORMAT} file")
    return dict(zip(data["modes"], data["q"]))
