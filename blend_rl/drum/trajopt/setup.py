"""The setting of a trajectory optimisation: :class:`TrajOptSettings` (``algo=trajopt``) and :class:`DrumSetup`
(the env, the stroke skills and the kit's servo constants), and the hints its messages name.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from blend_rl.drum.config import TrajOptConfig
from blend_rl.envs.drumkit.kinematics import joint_limits
from blend_rl.envs.drumkit.score import Score, load_score
from blend_rl.envs.drumkit.skills import StrokeSkills
from blend_rl.envs.drumkit.wam import TIP_RADIUS, ready_posture, tip_site_id
from blend_rl.paths import resolve_path
from blend_rl.versioned import FileFormat

TRAIN_HINT = "python train.py experiment=drum_trajopt score=<file.mid>"
SKILLS_HINT = "python -m blend_rl.drum.fit_skills --demos data/drum/demos.npz --out data/drum/skills.pt"
#: When choosing the best re-timing round: one MIDI unit of mean velocity error weighs as much as this many ms of
#: mean timing error (a note 10 units off is as bad as 1 ms late: timing decides whether a note counts at all).
VELOCITY_MS = 0.1
#: follow_velocity: a note takes the loudest stroke style at or below its velocity if scaling that style's impact
#: speed up by at most this reaches it (see choose_styles).
STYLE_SCALE_UP = 1.6


class TrajectoryError(ValueError):
    """A trajectory file that cannot be used (missing, corrupt, made for another kit)."""


#: ``trajectory.npz`` (:mod:`blend_rl.drum.trajopt.files`); files before the helper: ``meta["format"]`` =
#: ``blend_rl.drum.trajectory.v1``, read the same.
FORMAT = FileFormat(
    "blend_rl.drum.trajectory",
    1,
    what="trajectory",
    fix=f"recreate it with `{TRAIN_HINT}`",
    error=TrajectoryError,
)


# ------------------------------------------------------------------------------------------------ settings


@dataclass
class TrajOptSettings(TrajOptConfig):
    """Trajectory optimisation settings: the schema of ``conf/algo/trajopt.yaml`` (keys documented there), validated.

    The fields are inherited from :class:`blend_rl.drum.config.TrajOptConfig`, so the config schema and the runtime
    settings cannot drift apart.
    """

    def __post_init__(self) -> None:
        choices = {"optimizer": ("lbfgs", "adam"), "windows": ("score", "pad"), "init": ("promp", "ready"),
                   "feedforward": ("inverse_dynamics", "servo", "none")}  # fmt: skip
        for key, valid in choices.items():
            if getattr(self, key) not in valid:
                raise ValueError(f"algo.{key} must be one of {list(valid)}, got {getattr(self, key)!r}")
        for key in ("iterations", "calibration_iterations", "history_size", "log_every", "linearise_every"):
            if int(getattr(self, key)) < (0 if "iterations" in key else 1):
                raise ValueError(f"algo.{key} must be >= {0 if 'iterations' in key else 1}, got {getattr(self, key)!r}")
        if int(self.timing_iterations) < 0:
            raise ValueError(f"algo.timing_iterations must be >= 0, got {self.timing_iterations!r}")
        for key in ("lr", "vaj_alpha", "timing_tol_ms", "timing_window_s", "torque_scale"):
            if not float(getattr(self, key)) > 0:
                raise ValueError(f"algo.{key} must be > 0, got {getattr(self, key)!r}")
        for key in (
            "torque_weight",
            "clearance_mm",
            "clearance_weight",
            "strike_depth_mm",
            "strike_weight",
            "strike_zone_s",
        ):
            if not float(getattr(self, key)) >= 0:
                raise ValueError(f"algo.{key} must be >= 0, got {getattr(self, key)!r}")
        if not float(self.velocity_tol) > 0:
            raise ValueError(f"algo.velocity_tol must be > 0 (MIDI units), got {self.velocity_tol!r}")
        gr = list(self.velocity_gain_range)
        if len(gr) != 2 or not 0 < float(gr[0]) <= 1.0 <= float(gr[1]):
            raise ValueError(
                f"algo.velocity_gain_range must be [low, high] with 0 < low <= 1 <= high (1 = the "
                f"stroke as planned), got {self.velocity_gain_range!r}"
            )

    @classmethod
    def from_mapping(cls, cfg: Mapping[str, Any]) -> TrajOptSettings:
        names = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in dict(cfg).items() if k in names})


# ------------------------------------------------------------------------------------------------ setup


def _style_names(skills_path: Path | None, skills: StrokeSkills) -> dict[str, list[str]]:
    """Per pad, names of its ProMPs: the fit's ``styles`` (JSON sidecar ``skills.fit.json`` or ``skills.json``
    next to ``skills.pt``) or ``promp<i>``."""
    names: list[str] | None = None
    if skills_path is not None:
        for sidecar in (skills_path.with_suffix(".fit.json"), skills_path.with_suffix(".json")):
            try:
                names = [str(n) for n in json.loads(sidecar.read_text()).get("styles", [])]
            except (OSError, ValueError, AttributeError, TypeError):
                names = None
            if names:
                break
    out = {}
    for pad, lst in skills.promps.items():
        out[pad] = names if names and len(names) == len(lst) else [f"promp{i}" for i in range(len(lst))]
    return out


class DrumSetup:
    """The kit, the stroke skills and a :class:`DrumKitEnv` to play trajectories in.

    Args:
        env_options: :class:`~blend_rl.envs.drumkit.env.DrumKitConfig` options (``skills`` may be a path; a
            relative path that does not exist from the working directory is looked up in the repository).
        render: build the env with ``render_mode="rgb_array"`` (for videos).
    """

    def __init__(self, env_options: Mapping[str, Any], render: bool = False) -> None:
        from blend_rl.envs.drumkit.env import DrumKitEnv

        opts = dict(env_options)
        skills = opts.get("skills")
        self.skills_path: Path | None = None
        if skills is None:
            raise ValueError(f"env.skills is not set: trajectory optimisation needs stroke ProMPs; make them with "
                             f"`{SKILLS_HINT}`")  # fmt: skip
        if isinstance(skills, (str, os.PathLike)):
            path = resolve_path(skills)
            if not path.is_file():
                raise ValueError(f"stroke skills file {path} does not exist; make it with `{SKILLS_HINT}`")
            try:
                skills = StrokeSkills.load(path)
            except Exception as exc:  # pickle/zip/format errors: all mean "not a usable skills file"
                raise ValueError(f"cannot read stroke skills {path} ({exc}); remake it with `{SKILLS_HINT}`") from exc
            self.skills_path = path
        opts["skills"] = skills
        opts["init_noise"] = 0.0  # the plan starts exactly at the ready posture
        opts["score"] = None  # every play passes its score to reset()
        self.env = DrumKitEnv(opts, render_mode="rgb_array" if render else None)
        self.skills: StrokeSkills = self.env.skills
        self.kit = self.env.kit
        self.dof = self.env.dof
        self.pads = self.env.pad_names
        self.dt = float(self.env.dt)
        self.count_in_s = float(self.env.config.count_in_s)
        self.tail_s = float(self.env.config.tail_s)
        self.model = self.env.model
        self._data = mujoco.MjData(self.model)
        self.tip_site = tip_site_id(self.model)
        self.kp = self.model.actuator_gainprm[: self.dof, 0].copy()
        self.kv = -self.model.actuator_biasprm[: self.dof, 2].copy()
        limits = joint_limits(self.dof)
        self.q_lo, self.q_hi = limits[:, 0].astype(np.float64), limits[:, 1].astype(np.float64)
        self.ready = np.clip(ready_posture(self.dof).astype(np.float64), self.q_lo, self.q_hi)
        self.style_names = _style_names(self.skills_path, self.skills)
        force = np.abs(self.model.actuator_forcerange[: self.dof, 1]).astype(np.float64)
        self.force_limit = np.where(force > 0, force, np.inf)  # actuator torque limits [Nm] (inf: unlimited)
        # Pad geometry for the clearance / strike terms: centre xy, contact height of the tip centre, reach.
        self.pad_geometry = {p.name: (float(p.pos[0]), float(p.pos[1]), float(p.pos[2]) + TIP_RADIUS,
                                      float(p.radius) + TIP_RADIUS) for p in self.kit.pads}  # fmt: skip
        self.playable_pads = tuple(p for p in self.pads if p in self.skills.promps)

    def load_score(self, spec: Any) -> Score:
        """A score validated for this kit (the env's note map, minimum gap and unknown-note policy)."""
        cfg = self.env.config
        score = load_score(spec, note_map=cfg.note_map, kit_pads=self.pads, min_gap_s=cfg.min_gap_s,
                           drop_unknown=cfg.drop_unknown)  # fmt: skip
        lacking = sorted({n.pad for n in score.notes} - set(self.playable_pads))
        if lacking:
            raise ValueError(f"score {score.name!r} uses pad(s) {lacking} that have no stroke ProMPs (skills cover "
                             f"{list(self.skills.pads)}); refit them with `{SKILLS_HINT}`")  # fmt: skip
        return score

    def n_steps(self, score: Score) -> int:
        """Control steps of a performance of ``score`` (the env's episode length)."""
        end = self.count_in_s + score.duration_s + self.tail_s
        return max(1, int(math.ceil(end / self.dt - 1e-9)))

    def close(self) -> None:
        self.env.close()
