"""Potential-based shaping as a plain ``gymnasium.Wrapper``: blend sub-policies without blend_rl's training loop.

For a Stable-Baselines3, CleanRL or any other gymnasium user::

    from blend_rl.neural import load_policy

    policies = [load_policy(run, gamma=0.99) for run in ["outputs/reach", "outputs/push"]]
    env = PotentialShaping.from_policies(gym.make("Pusher-v5"), policies, gamma=0.99)

Each step's reward becomes ``r + gamma (1 - terminated) Phi(s') - Phi(s)`` with ``Phi = sum_i w_i V_i`` (minus
``(sum_i w_i - 1) V_0`` when a zero-reward policy is given: the entropy correction of ``shaping=value_corrected``).
These are the numbers of :class:`~blend_rl.shaping.transform.ValueShaping` in blend_rl's own loop (the same soft
values, :meth:`~blend_rl.neural.saved_policy.LoadedPolicy.soft_value`): ``Phi`` is 0 at terminal states and is kept
through a time-limit truncation, which the learner bootstraps. Potential-based shaping with a fixed ``Phi`` leaves the
optimal policy unchanged (Ng, Harada and Russell 1999; the maximum-entropy case: the thesis *Will it Blend?
Learning to Coexecute Subskills*, Atashak, TU Darmstadt, 2022), so the learner can use any discount, but the
shaping terms cancel along a trajectory only at the sub-policies' ``gamma``: pass the learner's.

``info`` gains ``reward_raw`` (the env's reward) and ``shaping_phi`` (``Phi(s)`` before the step).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import gymnasium as gym
import numpy as np
import torch

from blend_rl.shaping.transform import SoftValue


def _as_tensor(obs) -> torch.Tensor:
    return torch.as_tensor(np.asarray(obs), dtype=torch.float32)


class PotentialShaping(gym.Wrapper):
    """Shape a gymnasium env's reward with the soft values of frozen sub-policies.

    Args:
        env: the env to wrap (one env; for a vector env wrap each sub-env).
        values: soft values of the sub-policies (:class:`~blend_rl.shaping.transform.SoftValue`).
        gamma: the learner's discount.
        weights: ``w_i`` per sub-policy (default 1 each).
        zero_value: the zero-reward soft value ``V_0``; with it ``Phi`` is entropy corrected.
        obs_fn: the observation as the sub-policies saw it in training (default: a float32 tensor of the
            gymnasium observation, which is what blend_rl's gym envs feed their networks).
    """

    def __init__(
        self,
        env: gym.Env,
        values: Sequence[SoftValue],
        *,
        gamma: float,
        weights: Sequence[float] | None = None,
        zero_value: SoftValue | None = None,
        obs_fn: Callable[[object], torch.Tensor] = _as_tensor,
    ):
        super().__init__(env)
        if not values:
            raise ValueError("PotentialShaping needs at least one sub-policy value")
        if not 0.0 < gamma <= 1.0:
            raise ValueError(f"gamma={gamma} is outside (0, 1]")
        self.values = list(values)
        self.weights = [1.0] * len(self.values) if weights is None else [float(w) for w in weights]
        if len(self.weights) != len(self.values):
            raise ValueError(f"{len(self.weights)} weights for {len(self.values)} sub-policies")
        self.zero_value, self.gamma, self.obs_fn = zero_value, float(gamma), obs_fn
        self._phi = 0.0

    @classmethod
    def from_policies(
        cls,
        env: gym.Env,
        policies: Sequence,
        *,
        gamma: float,
        zero_policy=None,
        weights: Sequence[float] | None = None,
        n_samples: int = 4,
        obs_fn: Callable[[object], torch.Tensor] = _as_tensor,
    ) -> PotentialShaping:
        """Wrap ``env`` with the soft values of loaded sub-policies (:func:`blend_rl.neural.load_policy` of blend_rl
        run folders, ``policy.pt``; load them with ``gamma=`` to have a run of another discount refused by name).

        ``n_samples`` is the number of fixed-noise action samples in a SAC sub-policy's soft value (so that
        ``Phi`` is a deterministic function of the state). A policy of another discount than ``gamma`` is refused.
        """
        for i, p in enumerate([*policies, *([zero_policy] if zero_policy is not None else [])]):
            if getattr(p, "gamma", None) is not None and abs(float(p.gamma) - float(gamma)) > 1e-12:
                raise ValueError(
                    f"sub-policy {i} was trained with gamma={float(p.gamma):g}, but the shaping uses "
                    f"gamma={float(gamma):g}: its soft values are on another scale; pass its gamma"
                )
        values = [p.soft_value(n_samples) for p in policies]
        zero = None if zero_policy is None else zero_policy.soft_value(n_samples)
        return cls(env, values, gamma=gamma, weights=weights, zero_value=zero, obs_fn=obs_fn)

    @torch.no_grad()
    def potential(self, obs) -> float:
        """``Phi(s) = sum_i w_i V_i(s) - (sum_i w_i - 1) V_0(s)`` (the last term only with a zero-reward value)."""
        x = self.obs_fn(obs)
        phi = sum(w * float(v.value(x)) for w, v in zip(self.weights, self.values))
        if self.zero_value is not None:
            phi -= (sum(self.weights) - 1.0) * float(self.zero_value.value(x))
        return phi

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self._phi = self.potential(obs)
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        phi_next = 0.0 if terminated else self.potential(obs)
        shaped = float(reward) + self.gamma * phi_next - self._phi
        info = {**info, "reward_raw": float(reward), "shaping_phi": self._phi}
        self._phi = phi_next
        return obs, shaped, terminated, truncated, info
