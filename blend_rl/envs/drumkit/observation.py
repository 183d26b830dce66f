"""The observation of :class:`~blend_rl.envs.drumkit.env.DrumKitEnv`: its layout, bounds and scaling, and the
per-step features.

Observation (float32, see :attr:`DrumKitEnv.obs_layout` for the slices)
----------------------------------------------------------------------
``[qpos (dof), qvel (dof), joint targets (dof), tip position (3), tip linear velocity (3),
K x (time until onset, pad one-hot (n_pads), target velocity / 127)]``. With ``obs_scaling`` the arm
features are centred on the ready posture (and its tip position) and divided by typical spreads (0.5 rad,
5 rad/s, 0.3 m, 3 m/s): O(1) inputs for a network. The joint targets are included
because the action integrates them: without them the observation would not be Markov. Upcoming notes are
the next ``K = n_upcoming`` notes with onset ``>=`` the current time, in time order (with ``recent_note``, one
more block: the last note whose onset has passed, its first entry the time *since* its onset, clipped the same
way, all zero before the first note: the follow-through of a stroke is then Markov too); their time until
onset is clipped to ``[0, horizon_s]``; slots past the score's end are all zero (an all-zero one-hot
marks them). Pad one-hots follow the kit's pad order.
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np
from gymnasium import spaces

__all__ = ["ObservationMixin"]


class ObservationMixin:
    """Observation space and features of :class:`~blend_rl.envs.drumkit.env.DrumKitEnv` (a mixin: they read the
    env's model, data, joint limits and the current score's note table)."""

    def _make_observation_space(self, cfg: Any, dof: int, n_pads: int) -> int:
        """Set ``obs_layout``, ``observation_space`` and the scaling; return the observation's length."""
        self.K = K = int(cfg.n_upcoming)
        self._horizon = float(cfg.horizon_s)
        self._note_width = 2 + n_pads
        layout: dict[str, slice] = {}
        i = 0
        for name, size in (("qpos", dof), ("qvel", dof), ("target", dof), ("tip_pos", 3), ("tip_vel", 3)):
            layout[name] = slice(i, i + size)
            i += size
        layout["notes"] = slice(i, i + K * self._note_width)
        self._recent = bool(cfg.recent_note)
        n_recent = self._note_width if self._recent else 0
        layout["recent"] = slice(i + K * self._note_width, i + K * self._note_width + n_recent)
        self.obs_layout = layout
        self._n_arm = i
        obs_dim = i + K * self._note_width + n_recent
        # Generous finite bounds for the arm part (observations are clipped to them, so they always lie in
        # the space): joint limits +- 0.5 rad, 100 rad/s, targets within the limits, tip within 5 m, 50 m/s.
        low = np.zeros(obs_dim, dtype=np.float32)
        high = np.zeros(obs_dim, dtype=np.float32)
        low[layout["qpos"]], high[layout["qpos"]] = self._q_lo - 0.5, self._q_hi + 0.5
        low[layout["qvel"]], high[layout["qvel"]] = -100.0, 100.0
        low[layout["target"]], high[layout["target"]] = self._q_lo, self._q_hi
        low[layout["tip_pos"]], high[layout["tip_pos"]] = -5.0, 5.0
        low[layout["tip_vel"]], high[layout["tip_vel"]] = -50.0, 50.0
        self._arm_low = low[:i].copy()
        self._arm_high = high[:i].copy()
        # obs_scaling: the arm features as O(1) numbers around the ready posture (an MLP learns far better from
        # them than from raw radians, rad/s and metres of very different spreads).
        self._obs_scaling = bool(cfg.obs_scaling)
        if self._obs_scaling:
            d0 = mujoco.MjData(self.model)
            d0.qpos[:] = self._ready
            mujoco.mj_forward(self.model, d0)
            tip0 = d0.site_xpos[self._tip_site].copy()
            self._obs_offset = np.concatenate([self._ready, np.zeros(dof), self._ready, tip0, np.zeros(3)])
            self._obs_inv_scale = 1.0 / np.concatenate(
                [np.full(dof, 0.5), np.full(dof, 5.0), np.full(dof, 0.5), np.full(3, 0.3), np.full(3, 3.0)]
            )
            low[:i] = (low[:i] - self._obs_offset) * self._obs_inv_scale
            high[:i] = (high[:i] - self._obs_offset) * self._obs_inv_scale
        note_hi = np.ones(self._note_width, dtype=np.float32)
        note_hi[0] = float(cfg.horizon_s)
        low[layout["notes"]] = 0.0
        high[layout["notes"]] = np.tile(note_hi, K)
        if self._recent:
            low[layout["recent"]] = 0.0
            high[layout["recent"]] = note_hi
        self.observation_space = spaces.Box(low, high, dtype=np.float32)
        return obs_dim

    def _observation(self) -> np.ndarray:
        d = self.data
        obs = self._obs
        dof = self.dof
        obs[:dof] = d.qpos
        obs[dof : 2 * dof] = d.qvel
        obs[2 * dof : 3 * dof] = self._target
        obs[3 * dof : 3 * dof + 3] = d.site_xpos[self._tip_site]
        mujoco.mj_objectVelocity(self.model, d, mujoco.mjtObj.mjOBJ_SITE, self._tip_site, self._tip_vel, 0)
        obs[3 * dof + 3 : 3 * dof + 6] = self._tip_vel[3:]
        arm = obs[: self._n_arm]
        np.maximum(arm, self._arm_low, out=arm)
        np.minimum(arm, self._arm_high, out=arm)
        if self._obs_scaling:
            arm -= self._obs_offset
            arm *= self._obs_inv_scale
        if self.K or self._recent:
            now = d.time - float(self.config.count_in_s)
            onsets = self._onset_list
            p = self._obs_ptr
            while p < len(onsets) and onsets[p] < now:
                p += 1
            self._obs_ptr = p
        if self._recent:
            rec = self.obs_layout["recent"]
            if p > 0:
                row = self._note_table[p - 1].copy()
                row[0] = min(max(now - row[0], 0.0), self._horizon)
                obs[rec] = row
            else:
                obs[rec] = 0.0
        if self.K:
            block = self._note_table[p : p + self.K].copy()
            valid = self._note_valid[p : p + self.K]
            dt = block[:, 0] - now
            np.maximum(dt, 0.0, out=dt)
            np.minimum(dt, self._horizon, out=dt)
            dt[~valid] = 0.0
            block[:, 0] = dt
            obs[self.obs_layout["notes"]] = block.reshape(-1)
        return obs.copy()
