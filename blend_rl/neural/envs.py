"""TorchRL envs for the neural runs: ``make_env(cfg)``, reward terms, the sub-reward override, the shaping seam.

Every env is a gymnasium env wrapped by TorchRL's ``GymEnv`` and a fixed transform stack:

1. :class:`RewardTermsReader` (an info-dict reader on the ``GymEnv``) copies the reward terms that gymnasium
   reports in ``info`` into ``("next", "reward_terms", <term>)`` (a transform never sees ``info``, so this part
   has to be a reader). MuJoCo envs report them as top-level info keys (HalfCheetah-v5: ``reward_forward``,
   ``reward_ctrl``; Pusher-v5: ``reward_near``, ``reward_dist``, ``reward_ctrl``), the Taxi wrapper in
   ``info["reward_terms"]``;
2. ``DoubleToFloat`` (MuJoCo observations are float64) and, for Taxi, :class:`OneHotObservation`;
3. ``StepCounter`` (episode lengths; the time limit itself is gymnasium's ``TimeLimit``, so a time-out arrives as
   ``truncated=True, terminated=False`` and the losses bootstrap through it);
4. :class:`RewardTerms`: checks that the terms add up to the env reward (the contract of ARCHITECTURE.md) and, when
   ``env.subreward`` names a sub-reward, replaces ``("next", "reward")`` by that weighted group of terms;
5. optional extra transforms (the collector-side half of reward shaping, see :func:`make_shaping`).

The training env and the evaluation env are separate instances with separate seeds, so evaluating never disturbs
the training episode in flight.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping, Sequence
from typing import Any

import torch
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDictBase
from torchrl.data import Bounded, Composite, Unbounded
from torchrl.envs import Compose, DoubleToFloat, EnvBase, GymEnv, StepCounter, Transform, TransformedEnv
from torchrl.envs.gym_like import BaseInfoDictReader

from blend_rl.envs.subrewards import check_split
from blend_rl.neural.task import get_task, registered_tasks

TERMS_KEY = "reward_terms"
# Contract with reward shaping (blend_rl/shaping/transform.py): a transform that changes ("next", "reward") keeps
# the reward it received in ("next", RAW_REWARD_KEY); the loop then logs both.
RAW_REWARD_KEY = "reward_raw"
TAXI_TERMS = ("move", "dropoff", "illegal", "wall")
EVAL_SEED_OFFSET = 10_000  # the eval env's seed is seed + this: its episodes never repeat the training ones


# ------------------------------------------------------------------------------------------------- reward terms


class RewardTermsReader(BaseInfoDictReader):
    """Info-dict reader writing each named reward term as a float32 ``(1,)`` entry under ``reward_terms``.

    Terms are read from ``info[<term>]`` or, when present, ``info[source_key][<term>]`` (``"reward_terms"``; the
    drum kit's per-pad split is ``"pad_reward_terms"``). A term missing from
    a step's info (e.g. at reset) reads 0, so the entry always exists and stacks.
    """

    def __init__(self, terms: Sequence[str], source_key: str = TERMS_KEY):
        self.terms = list(terms)
        self.source_key = source_key
        self._spec = Composite({TERMS_KEY: Composite({t: Unbounded((1,), dtype=torch.float32) for t in self.terms})})

    def __call__(self, info_dict: Mapping[str, Any], tensordict: TensorDictBase) -> TensorDictBase:
        source = info_dict.get(self.source_key, info_dict) if isinstance(info_dict, Mapping) else {}
        for term in self.terms:
            tensordict.set((TERMS_KEY, term), torch.tensor([float(source.get(term, 0.0))], dtype=torch.float32))
        return tensordict

    @property
    def info_spec(self) -> Composite:
        return self._spec


class RewardTerms(Transform):
    """Checks that the reward terms sum to the env reward; optionally trains on a weighted group of them.

    Args:
        terms: names of the terms under ``("next", "reward_terms")``.
        weights: ``{term: weight}`` of the sub-reward to train on; None keeps the env reward.
        check_tolerance: absolute + relative tolerance of the sum check (float32 terms of a float64 reward).

    Raises (at the first step that violates it) ``ValueError`` naming the terms and the gap: a term list that does
    not cover the env's reward would silently train on the wrong objective.
    """

    def __init__(self, terms: Sequence[str], weights: Mapping[str, float] | None = None, check_tolerance: float = 1e-4):
        super().__init__(in_keys=[], out_keys=[])
        self.terms = list(terms)
        unknown = sorted(set(weights or {}) - set(self.terms))
        if unknown:
            raise ValueError(
                f"sub-reward weights use unknown reward term(s) {unknown}; the env's terms are {self.terms}"
            )
        self.weights = None if weights is None else {t: float(w) for t, w in weights.items()}
        self.check_tolerance = float(check_tolerance)

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        reward = next_tensordict.get("reward")
        values = [next_tensordict.get((TERMS_KEY, t)) for t in self.terms]
        if self.terms:
            total = torch.stack(values).sum(0)
            gap = (total - reward).abs().max().item()
            if gap > self.check_tolerance * (1.0 + reward.abs().max().item()):
                raise ValueError(
                    f"the reward terms {self.terms} do not sum to the env reward (gap {gap:.3g} on a step with "
                    f"reward {reward.flatten()[0].item():.4g}); list every term the env reports in env.terms"
                )
        if self.weights is not None:
            sub = torch.zeros_like(reward)
            for term, value in zip(self.terms, values, strict=True):
                sub = sub + self.weights.get(term, 0.0) * value
            next_tensordict.set("reward", sub)
        return next_tensordict

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        return tensordict  # an env transform only: nothing to do on replay-buffer samples


class OneHotObservation(Transform):
    """Integer ``observation`` in ``[0, n)`` -> float32 one-hot ``(n,)`` (Taxi's 500 states for an MLP)."""

    def __init__(self, n: int, key: str = "observation"):
        super().__init__(in_keys=[key], out_keys=[key])
        self.n = int(n)

    def _apply_transform(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.nn.functional.one_hot(obs.long(), self.n).to(torch.float32)

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        return self._call(tensordict_reset)

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        spec = observation_spec[self.in_keys[0]]
        observation_spec[self.out_keys[0]] = Bounded(
            0.0, 1.0, (*spec.shape, self.n), dtype=torch.float32, device=spec.device
        )
        return observation_spec


# ----------------------------------------------------------------------------------------------------- sub-rewards


def subreward_weights(env_cfg: DictConfig) -> dict[str, float] | None:
    """``{term: weight}`` of ``env.subreward`` (None for the full env reward), after checking the whole split.

    The split must be a partition of the reward: every term's weights across ``env.subrewards`` add up to 1, so
    the sub-rewards sum to the env reward on every transition (the same rule the tabular ``SubRewards`` enforces).
    """
    terms = list(env_terms(env_cfg))
    split = OmegaConf.to_container(env_cfg.subrewards) if env_cfg.subrewards is not None else {}
    split = check_split(split, terms)  # the one split check (blend_rl/envs/subrewards.py)
    if env_cfg.subreward is None:
        return None
    if env_cfg.subreward == "zero":  # the entropy bonus alone: V_0 for shaping=value_corrected
        return {t: 0.0 for t in terms}
    if env_cfg.subreward not in split:
        raise ValueError(
            f"env.subreward={env_cfg.subreward!r} is not one of env.subrewards {sorted(split)} "
            "(or 'zero', the zero reward)"
        )
    return {t: float(w) for t, w in split[env_cfg.subreward].items()}


def env_terms(env_cfg: DictConfig) -> tuple[str, ...]:
    """The reward-term names of ``cfg.env`` (a registered task's own, :mod:`blend_rl.neural.task`)."""
    if env_cfg.kind == "taxi_onehot":
        return TAXI_TERMS
    if env_cfg.kind == "gym":
        return tuple(env_cfg.terms)
    task = get_task(env_cfg.kind)
    if task is not None:
        return tuple(task.reward_terms(env_cfg))
    kinds = ["gym", "taxi_onehot", *registered_tasks()]
    raise ValueError(
        f"env.kind={env_cfg.kind!r} has no neural env builder; neural runs take env.kind="
        f"{', '.join(kinds[:-1])} or {kinds[-1]} (env=halfcheetah, env=pusher, env=taxi_onehot"
        + "".join(f", env={k}" for k in registered_tasks())
        + ")"
    )


# ---------------------------------------------------------------------------------------------------------- envs


def _base_env(env_cfg: DictConfig, options: Mapping[str, Any] | None = None) -> tuple[EnvBase, list[Transform]]:
    """The ``GymEnv`` of ``cfg.env`` and the env-specific transforms that follow it (``options``: tasks only)."""
    task = get_task(env_cfg.kind) if env_cfg.kind not in ("gym", "taxi_onehot") else None
    if options and task is None:
        raise ValueError(
            f"env options {sorted(options)} can only be given to env.kind={' or '.join(registered_tasks())}"
        )
    if env_cfg.kind == "gym":
        kwargs = dict(OmegaConf.to_container(env_cfg.make_kwargs, resolve=True) or {})
        if env_cfg.time_limit is not None:
            kwargs["max_episode_steps"] = int(env_cfg.time_limit)
        return GymEnv(env_cfg.id, **kwargs), [DoubleToFloat()]
    if env_cfg.kind == "taxi_onehot":
        import blend_rl.envs.taxi  # noqa: F401  (registers blend_rl/TaxiWalls-v0)

        env = GymEnv(
            "blend_rl/TaxiWalls-v0",
            rainy_probability=float(env_cfg.rainy_probability),
            wall_penalty=float(env_cfg.wall_penalty),
            time_limit=int(env_cfg.time_limit),
            categorical_action_encoding=True,
        )
        return env, [OneHotObservation(env.observation_spec["observation"].space.n)]
    if task is not None:
        return task.make_env(env_cfg, options)
    env_terms(env_cfg)  # raises the message naming the valid kinds
    raise AssertionError("unreachable")


def make_env(
    env_cfg: DictConfig,
    *,
    seed: int | None = None,
    transforms: Sequence[Transform] | None = None,
    options: Mapping[str, Any] | None = None,
) -> TransformedEnv:
    """Build ``cfg.env`` as a TorchRL env (see the module docstring for the transform stack).

    Args:
        env_cfg: the ``env`` config node.
        seed: seeds the env (gymnasium reset seed, then its own stream); None leaves it unseeded.
        transforms: appended last, e.g. a shaping transform on the training env.
        options: extra gymnasium options of a task's env (drum kit: a fixed ``score`` to replay a
            demonstration on); registered tasks only (:mod:`blend_rl.neural.task`).
    """
    weights = subreward_weights(env_cfg)
    base, specific = _base_env(env_cfg, options)
    terms = env_terms(env_cfg)
    task = get_task(env_cfg.kind) if env_cfg.kind not in ("gym", "taxi_onehot") else None
    base.set_info_dict_reader(RewardTermsReader(terms, task.terms_key if task is not None else TERMS_KEY))
    stack = [*specific, StepCounter(), RewardTerms(terms, weights)]
    stack += [t.clone() if t.parent is not None else t for t in (transforms or [])]
    env = TransformedEnv(base, Compose(*stack))
    if seed is not None:
        env.set_seed(int(seed))
    return env


def env_factory(env_cfg: DictConfig, *, seed: int | None = None, transforms: Sequence[Transform] | None = None):
    """A picklable zero-argument constructor of :func:`make_env` (what collector worker processes receive)."""
    container = OmegaConf.create(OmegaConf.to_container(env_cfg, resolve=True))
    return functools.partial(make_env, container, seed=seed, transforms=list(transforms or []))


def time_limit(env: EnvBase, default: int = 10_000) -> int:
    """The episode step limit gymnasium enforces on ``env`` (a safety bound for evaluation rollouts)."""
    base = env.base_env if isinstance(env, TransformedEnv) else env
    spec = getattr(getattr(base, "_env", None), "spec", None)
    limit = getattr(spec, "max_episode_steps", None)
    return int(limit) if limit else int(default)


def env_signature(env: EnvBase) -> dict:
    """What a trained policy depends on: observation size, action kind and size, action bounds (plain values).

    Stored in checkpoints and ``policy.pt``; compared when a run is resumed or a policy is loaded.
    """
    obs = env.observation_spec["observation"]
    action = env.action_spec
    sig: dict[str, Any] = {"observation_key": "observation", "observation_dim": int(obs.shape[-1])}
    if action.domain == "discrete":
        sig.update(action_kind="discrete", n_actions=int(action.space.n))
    else:
        sig.update(
            action_kind="continuous",
            action_dim=int(action.shape[-1]),
            action_low=[float(x) for x in action.space.low.flatten()],
            action_high=[float(x) for x in action.space.high.flatten()],
        )
    return sig


def check_finite_bounds(sig: dict) -> None:
    """SAC's TanhNormal needs a bounded action box."""
    if sig["action_kind"] == "continuous":
        bounds = sig["action_low"] + sig["action_high"]
        if not all(math.isfinite(b) for b in bounds):
            raise ValueError(
                "SAC needs finite action bounds (a TanhNormal policy squashes into the box); this env's "
                f"action space is [{sig['action_low']}, {sig['action_high']}]"
            )


# --------------------------------------------------------------------------------------------------- shaping seam


def make_shaping(
    cfg: DictConfig, *, env_signature: dict | None = None, device: str = "cpu"
) -> tuple[list[Transform] | None, Transform | None]:
    """The reward-shaping seam of the loop: ``(train-env transforms, replay-buffer transform)``.

    * the env transforms are appended to the *training* env only (collector side: data enter the buffer shaped);
    * the replay-buffer transform runs on every sampled batch (shaping on sample: the buffer keeps raw rewards, so
      the potential can change during training without invalidating stored data).

    Either may be None. A transform that changes ``("next", "reward")`` must keep the reward it received in
    ``("next", "reward_raw")`` (:data:`RAW_REWARD_KEY`); the loop logs both. Evaluation never sees either: it
    always measures the unshaped objective.

    ``shaping=none`` returns ``(None, None)``; the potential modes build a
    :class:`~blend_rl.shaping.transform.ValueShaping` from frozen sub-policies
    (:func:`blend_rl.shaping.factory.make_value_shaping`).
    """
    from blend_rl.neural.checkpoint import load_policy
    from blend_rl.shaping.factory import make_value_shaping

    # Envs step on the CPU: a collector-side transform (shaping.where=env) holds its sub-policies there, a
    # replay-buffer one (where=replay) on the learner's device, beside the storage it samples from.
    shaping = cfg.get("shaping")
    where = shaping.get("where", "env") if shaping is not None else "env"
    return make_value_shaping(
        cfg, env_signature=env_signature, load_policy=load_policy, device="cpu" if where == "env" else device
    )
