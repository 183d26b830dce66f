"""The two tabular algorithms behind one interface, built by :func:`make_tabular_algo` from ``cfg.algo``.

An algorithm learns ``L`` Q-tables at once for a batched :class:`~blend_rl.shaping.potentials.RewardSpec`:

* :meth:`TabularAlgo.subpolicies` trains sub-policies (one per row of the spec) to the algorithm's full budget;
  with ``cumulants`` (``(L, C, T)``: the sub-reward split, per learner) it also leaves in :attr:`evaluations`
  ``(L, C + 1, S, A)`` each sub-policy's values on every cumulant plus its entropy term (exact for soft VI,
  :mod:`blend_rl.tabular.policy_eval`; learned off-policy along the way for Q-learning): what GPI needs;
* ``seed`` is an int or one seed per learner (row); learners of one seed share its random stream;
* :meth:`TabularAlgo.composite` trains composite learners from initial tables ``q0``, calling ``on_eval(x, q)`` on
  its evaluation schedule, where ``x`` counts iterations (soft VI) or env steps per learner (Q-learning).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from typing import Protocol

import numpy as np
import torch
from torch import Tensor

from blend_rl.envs.tabular import TabularModel, VecTabularEnv
from blend_rl.shaping.potentials import RewardSpec
from blend_rl.tabular.policy_eval import evaluate_subpolicies
from blend_rl.tabular.soft_q import TabularSoftQ, train_soft_q
from blend_rl.tabular.soft_vi import soft_value_iteration

SUBPOLICY_STARTS = ("env", "uniform")

EvalFn = Callable[[int, Tensor], None]
ProgressFn = Callable[[int], None]


class TabularAlgo(Protocol):
    name: str
    alpha: float
    gamma: float
    x_unit: str  # "iterations" or "steps"
    subpolicy_budget: int
    composite_budget: int

    def subpolicies(
        self, spec: RewardSpec, seed, progress: ProgressFn | None = None, cumulants: Tensor | None = None
    ) -> Tensor: ...

    def composite(
        self, spec: RewardSpec, q0: Tensor, seed, on_eval: EvalFn, progress: ProgressFn | None = None
    ) -> Tensor: ...


class SoftVI:
    """Exact soft value iteration (``algo=soft_vi``): sub-policies to convergence, composites for a fixed count."""

    x_unit = "iterations"

    def __init__(self, cfg, model: TabularModel):
        self.name = "soft_vi"
        self.model = model
        self.alpha, self.gamma = float(cfg.alpha), float(cfg.gamma)
        self.tol, self.max_iterations = float(cfg.subpolicy_tol), int(cfg.max_iterations)
        self.composite_budget = int(cfg.iterations)
        self.subpolicy_budget = 0  # set to the iterations actually used once sub-policies converge
        self.evaluations = None
        self._terms = model.term_stack()

    def _reward(self, spec: RewardSpec, x: int | None = None) -> Tensor:
        return spec.on_model(self._terms, self.model.next_state, self.model.terminated, x)

    def subpolicies(self, spec, seed, progress=None, cumulants=None):
        q, k = soft_value_iteration(
            self.model, self._reward(spec), self.alpha, self.gamma, tol=self.tol, max_iterations=self.max_iterations
        )
        self.subpolicy_budget = k
        self.evaluations = (
            None
            if cumulants is None
            else torch.cat(
                [
                    evaluate_subpolicies(self.model, q[k : k + 1], cumulants[k], self.alpha, self.gamma)
                    for k in range(q.shape[0])
                ]
            )
        )
        return q

    def composite(self, spec, q0, seed, on_eval, progress=None):
        def callback(k, q):
            on_eval(k, q)
            if progress is not None and k > 0:
                progress(1)

        fading = None if spec.fade is None else (lambda k: self._reward(spec, k))
        q, _ = soft_value_iteration(
            self.model,
            self._reward(spec),
            self.alpha,
            self.gamma,
            iterations=self.composite_budget,
            q0=q0.to(self.model.prob),
            callback=callback,
            reward_at=fading,
        )
        return q


class TabularSoftQLearning:
    """Model-free tabular soft Q-learning (``algo=tabular_soft_q``); the model only builds the simulator."""

    x_unit = "steps"

    def __init__(self, cfg, model: TabularModel):
        self.name = "tabular_soft_q"
        self.cfg = cfg
        self.model = model
        self.alpha, self.gamma = float(cfg.alpha), float(cfg.gamma)
        self.subpolicy_budget = int(cfg.subpolicy_steps)
        self.composite_budget = int(cfg.steps)
        self.evaluations = None
        start = cfg.get("subpolicy_start", "env")
        if start not in SUBPOLICY_STARTS:
            raise ValueError(
                f"algo.subpolicy_start={start!r}; choose env (the env's own start distribution) or "
                f"uniform (every non-terminal state equally likely)"
            )
        self.subpolicy_start = start
        # Sub-policies may start anywhere (coverage); the composite always starts from the env's own distribution.
        self._sub_model = model if start == "env" else replace(model, start=uniform_start(model))

    def _learner(self, q0: np.ndarray, total_steps: int, cumulants=None) -> TabularSoftQ:
        c = self.cfg
        return TabularSoftQ(
            q0,
            self.alpha,
            self.gamma,
            lr=c.lr,
            lr_schedule=c.lr_schedule,
            lr_power=c.lr_power,
            lr_min=c.lr_min,
            total_steps=total_steps,
            explore_temperature=c.explore_temperature,
            cumulants=cumulants,
        )

    def _train(self, spec, q0, steps, seeds, phase, on_eval, progress, cumulants=None):
        # One random stream per seed and phase; every learner of a seed shares it (common random numbers), and
        # sub-policy and composite training never share draws. ``seeds`` is an int or one seed per learner.
        seeds = np.broadcast_to(np.asarray(seeds), (spec.n_learners,))
        unique, streams = np.unique(seeds, return_inverse=True)
        pairs = [np.random.SeedSequence([int(s), phase]).spawn(2) for s in unique]
        env_rngs = [np.random.default_rng(p[0]) for p in pairs]
        act_rngs = [np.random.default_rng(p[1]) for p in pairs]
        learner = self._learner(q0, steps, cumulants)
        env = VecTabularEnv(self._sub_model if phase == 0 else self.model, spec.n_learners, env_rngs, streams)
        train_soft_q(
            learner,
            env,
            spec.numpy(),
            steps,
            act_rngs,
            eval_every=int(self.cfg.eval_every),
            on_eval=on_eval,
            on_progress=progress,
            streams=streams,
        )
        if learner.evals is not None:
            self.evaluations = torch.from_numpy(learner.evals)
        return torch.from_numpy(learner.q)

    def subpolicies(self, spec, seed, progress=None, cumulants=None):
        q0 = np.zeros((spec.n_learners, self.model.n_states, self.model.n_actions))
        self.evaluations = None
        return self._train(
            spec,
            q0,
            self.subpolicy_budget,
            seed,
            0,
            None,
            progress,
            None if cumulants is None else cumulants.cpu().numpy(),
        )

    def composite(self, spec, q0, seed, on_eval, progress=None):
        def eval_numpy(step, q):
            on_eval(step, torch.from_numpy(q))

        return self._train(spec, q0.cpu().numpy(), self.composite_budget, seed, 1, eval_numpy, progress)


def uniform_start(model: TabularModel) -> Tensor:
    """``(S,)`` every non-terminal state equally likely: the states an episode can be in (reachable from a start
    state without a terminating step), each with the same probability."""
    reach = model.start > 0
    step = model.prob > 0
    step &= ~model.terminated
    while True:
        nxt = reach.clone()
        nxt[model.next_state[reach][step[reach]]] = True
        if bool((nxt == reach).all()):
            break
        reach = nxt
    return reach.to(model.prob.dtype) / reach.sum()


TABULAR_ALGOS = {"soft_vi": SoftVI, "tabular_soft_q": TabularSoftQLearning}


def make_tabular_algo(cfg, model: TabularModel) -> TabularAlgo:
    """Build the algorithm named by ``cfg.name``."""
    if cfg.name not in TABULAR_ALGOS:
        raise ValueError(
            f"algo {cfg.name!r} is not a tabular algorithm; tabular experiments take {sorted(TABULAR_ALGOS)}"
        )
    return TABULAR_ALGOS[cfg.name](cfg, model)
