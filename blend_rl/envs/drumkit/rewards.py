"""The reward terms of :class:`~blend_rl.envs.drumkit.env.DrumKitEnv` (thesis Eqs. 6.1-6.2 plus hit / wrong).

Reward
------
``reward = sum_k weights[k] * info["reward_terms"][k]`` over the terms

* ``promp`` (Eq. 6.1): ``sum_j log sum_i exp(log p_j(i)(y_t | z_j(t)))`` over the kit pads ``j`` that
  have stroke skills, with ``y_t`` the arm state (joint positions, plus velocities when the skills use
  them) at the end of the control step and ``z_j(t)`` the phase of pad ``j``'s active stroke window
  (:func:`blend_rl.envs.drumkit.skills.stroke_phase`: the nearest upcoming-or-current note on that pad). A pad
  outside any window contributes ``promp_outside`` (0). No skills -> the term is 0. Densities are
  tabulated on a grid of ``promp_grid + 1`` phases at construction (nearest grid phase is used at run
  time, i.e. within ``window / (2 promp_grid)`` = 0.25 ms by default), so the per-step cost is a few small
  numpy ops; ``promp_floor`` optionally clips each pad's log-density from below.
* ``vaj`` (Eq. 6.2): ``-sum_joints(vel^2 + acc^2 + jerk^2) / vaj_alpha`` with backward finite differences
  at the control rate (zero velocity/acceleration history at reset) of the trajectory the policy
  optimises: the commanded joint targets (``vaj_source="target"``, default; the thesis's ``tr``) or the
  measured joint positions (``"qpos"``, which also charges the unavoidable jerk of every stick impact).
* ``hit``: for each detected hit on the pad of a not-yet-credited note with ``|t_hit - onset| <=
  hit_tolerance_s``: ``exp(-((t_hit - onset) / hit_sigma_s)^2)`` (times ``exp(-((v - v_note) /
  velocity_sigma)^2)`` if ``velocity_sigma`` is set). The nearest such note is credited, each note once.
* ``wrong`` (<= 0): ``-wrong_pad_penalty`` per uncredited hit while a note on another pad is open
  (within its tolerance window, not yet credited), ``-extra_hit_penalty`` per other uncredited hit, and
  ``-miss_penalty`` per note whose tolerance window ended without a credit (counted at the first control
  step after ``onset + hit_tolerance_s``; all still-open notes count as missed at the episode's end).

``info["pad_reward_terms"]`` splits the same reward by pad, **weighted** (they sum to the reward): ``vaj`` and,
per kit pad ``p``, ``promp_<p>`` (that pad's Eq. 6.1 share), ``hit_<p>`` (credits of notes on ``p``) and
``wrong_<p>`` (uncredited hits that landed on ``p``, wrong-pad or extra, and misses of notes on ``p``). A
per-pad subskill ("play the snare") trains on one pad's terms plus a share of ``vaj``
(``env.subrewards`` in ``conf/env/drumkit.yaml``).

:class:`PadDensity` tabulates one pad's Eq. 6.1 term; :class:`RewardTermsMixin` holds the env's hit crediting and
the ``promp`` term (the env's per-episode state: notes, credits, stroke-window pointers); ``DrumKitEnv.step``
adds the terms up.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from blend_rl.envs.drumkit.hits import Hit

__all__ = ["PadDensity", "RewardTermsMixin"]

_LOG_2PI = math.log(2.0 * math.pi)


class PadDensity:
    """Tabulated Eq. 6.1 inner term for one pad: log-sum-exp over its ProMPs on a phase grid."""

    def __init__(self, promps: Sequence[Any], with_velocities: bool, grid: int) -> None:
        import torch

        phases = torch.linspace(0.0, 1.0, grid + 1, dtype=torch.float64)
        means, inv_chols, consts = [], [], []
        for p in promps:
            p64 = p.to(dtype=torch.float64, device="cpu")
            mean, cov = p64.marginal(phases, with_velocities=with_velocities)
            try:
                chol = torch.linalg.cholesky(cov)
            except torch.linalg.LinAlgError as exc:
                raise ValueError(
                    "a stroke ProMP's marginal covariance is not positive definite on the phase grid; refit "
                    "it with a larger cov_reg or sigma_y"
                ) from exc
            eye = torch.eye(cov.shape[-1], dtype=torch.float64).expand_as(cov)
            inv_chols.append(torch.linalg.solve_triangular(chol, eye, upper=False))
            dim = cov.shape[-1]
            consts.append(-0.5 * dim * _LOG_2PI - chol.diagonal(dim1=-2, dim2=-1).log().sum(-1))
            means.append(mean)
        # (G, P, ...) so one grid index picks every ProMP's marginal with a single contiguous slice.
        self.mean = torch.stack(means, 1).numpy().copy()
        self.inv_chol = torch.stack(inv_chols, 1).numpy().copy()
        self.const = torch.stack(consts, 1).numpy().copy()
        self.grid = grid

    def __call__(self, y: np.ndarray, phase: float) -> float:
        g = int(phase * self.grid + 0.5)
        g = 0 if g < 0 else (self.grid if g > self.grid else g)
        white = np.einsum("pij,pj->pi", self.inv_chol[g], y - self.mean[g])
        lp = self.const[g] - 0.5 * np.einsum("pi,pi->p", white, white)
        if lp.shape[0] == 1:
            return float(lp[0])
        m = float(lp.max())
        return m + math.log(float(np.exp(lp - m).sum()))


class RewardTermsMixin:
    """The hit crediting and the ``promp`` term of :class:`~blend_rl.envs.drumkit.env.DrumKitEnv` (a mixin: they
    read and update the env's episode state)."""

    def _credit(self, hit: Hit, tol: float) -> float | None:
        """Credit ``hit`` to the nearest open note on its pad within ``tol``; return its reward or None."""
        pad = self._pad_index.get(hit.pad, -1)
        onsets = self._onset_list
        best, best_dt = -1, math.inf
        i = self._miss_ptr
        while i < len(onsets) and onsets[i] <= hit.time_s + tol:
            dt = abs(hit.time_s - onsets[i])
            if not self._resolved[i] and self._note_pad[i] == pad and dt <= tol and dt < best_dt:
                best, best_dt = i, dt
            i += 1
        if best < 0:
            return None
        self._resolved[best] = True
        self._credited[best] = True
        cfg = self.config
        gain = math.exp(-(((hit.time_s - onsets[best]) / cfg.hit_sigma_s) ** 2))
        if cfg.velocity_sigma:
            gain *= math.exp(-(((hit.velocity - self._note_vel[best]) / cfg.velocity_sigma) ** 2))
        return gain

    def _other_pad_open(self, hit: Hit, tol: float) -> bool:
        pad = self._pad_index.get(hit.pad, -1)
        onsets = self._onset_list
        i = self._miss_ptr
        while i < len(onsets) and onsets[i] <= hit.time_s + tol:
            if not self._resolved[i] and self._note_pad[i] != pad and abs(hit.time_s - onsets[i]) <= tol:
                return True
            i += 1
        return False

    def _promp_term(self, q: np.ndarray, now: float, per_pad: list[float] | None = None) -> float:
        """Eq. 6.1 at score time ``now``; the window rule of :func:`blend_rl.envs.drumkit.skills.stroke_phase`.

        ``per_pad`` (one slot per kit pad), when given, receives each pad's contribution."""
        cfg = self.config
        y = np.concatenate([q, self.data.qvel]) if self.skills.with_velocities else q
        pre, post = self._pre, self._post
        length = pre + post
        total = 0.0
        floor = cfg.promp_floor
        for k, (_, density) in enumerate(self._densities):
            ons = self._pad_onsets[k]
            p = self._win_ptr[k]
            while p < len(ons) and ons[p] + post < now:
                p += 1
            self._win_ptr[k] = p
            if p < len(ons) and now >= ons[p] - pre:
                lp = density(y, (now - (ons[p] - pre)) / length)
                if floor is not None and lp < floor:
                    lp = floor
            else:
                lp = cfg.promp_outside
            total += lp
            if per_pad is not None:
                per_pad[self._densities[k][0]] += lp
        return total
