"""Build the neural shaping transform from config: sub-policy run folders -> frozen soft values -> ValueShaping.

Used by the neural loop's seam :func:`blend_rl.neural.envs.make_shaping`, which passes the neural layer's
``load_policy`` (this package sits below :mod:`blend_rl.neural` and imports nothing of it).
Config (``conf/shaping/*.yaml``):

* ``shaping.modes``: exactly one of ``none``, ``value``, ``value_corrected``, ``log_policy``, ``advantage`` for a
  neural run, or ``q_init`` / ``gpi_init`` (no reward transform: the critic is warm-started from ``sum_i Q_i``,
  :func:`make_q_prior`, or from ``max_i Q^{pi_i}_r``, :func:`blend_rl.neural.gpi.make_gpi_prior`);
* ``shaping.weights`` / ``shaping.scale_fade`` (``value`` / ``value_corrected``): ``Phi = sum_i beta_i V_i`` (minus
  ``(sum_i beta_i - 1) V_0``), its shaping term scaled from 1 to 0 over ``[start, end]`` online frames;
* ``shaping.subpolicies``: the run folders of the sub-policies (each a finished ``experiment=sac_gym`` run,
  typically with ``env.subreward=<name>``);
* ``shaping.zero_reward``: for ``value_corrected``, a run trained on the zero reward (all weights 0) on the same env;
* ``shaping.where``: ``env`` (shape in the env, collector side) or ``replay`` (store raw rewards, shape on sample);
* ``shaping.n_samples``: action samples per state in a SAC sub-policy's soft value (K). SAC sub-policies of one
  architecture get their ``Phi`` from :class:`~blend_rl.shaping.transform.FusedSACPotential` (one batched pass
  for all of them; the per-network path cost ~4x more per env step); bench/sac_throughput.py --shaping measures
  the overhead on the whole loop.
"""

from __future__ import annotations

from omegaconf import ListConfig, OmegaConf

from blend_rl.shaping.baselines import ComposedPolicy, SumQPrior
from blend_rl.shaping.modes import SUBPOLICIES_NEEDED, WEIGHTED, check_modes
from blend_rl.shaping.potentials import check_fade, check_weights
from blend_rl.shaping.transform import (
    SHAPING_MODES,
    FadeOnSample,
    FusedSACPotential,
    PotentialFade,
    ValueShaping,
    fixed_noise,
)

WHERE = ("env", "replay")


def soft_value_of(policy, n_samples: int):
    """``policy.soft_value(n_samples)``: the soft value of a :class:`~blend_rl.neural.saved_policy.LoadedPolicy`
    (kept as a function for older callers; :meth:`~blend_rl.neural.saved_policy.LoadedPolicy.soft_value` is the
    public way)."""
    return policy.soft_value(n_samples)


def fused_potential(policies, coefs, n_samples: int) -> FusedSACPotential | None:
    """One batched pass for ``sum_i c_i V_i`` when every policy is SAC with one network architecture, else None.

    Uses the same fixed noise as :func:`soft_value_of` (:func:`~blend_rl.shaping.transform.fixed_noise`, seed 0), so
    the numbers are the same.
    """
    if not policies or any(p.discrete or p.has_prior for p in policies):  # a warm-started policy's Q has a prior
        return None
    first = policies[0]

    def layers(modules):
        return tuple((type(m), tuple(m.weight.shape)) if hasattr(m, "weight") else type(m) for m in modules)

    def arch(p):
        sig = p.signature
        return (
            sig["observation_dim"],
            sig["action_dim"],
            tuple(sig["action_low"]),
            tuple(sig["action_high"]),
            len(p.q_nets),
            layers(p.actor_parts.mlp),
            layers(m for q in p.q_nets for m in q.mlp),
        )

    if any(arch(p) != arch(first) or p.device != first.device for p in policies):
        return None
    parts = first.actor_parts  # MLP obs -> 2 * action_dim, NormalParamExtractor, the TanhNormal's low / high
    return FusedSACPotential(
        [p.actor_parts.mlp for p in policies],
        parts.param_extractor,
        [[q.mlp for q in p.q_nets] for p in policies],
        [p.alpha for p in policies],
        coefs,
        parts.distribution_kwargs,
        fixed_noise(n_samples, first.signature["action_dim"]).to(first.device),
    )


NEURAL_MODES = (*SHAPING_MODES, "q_init", "gpi_init")  # the zero-shot q_sum / max_q / gpi: blend_rl.experiments.neural
TABULAR_ONLY_OPTIONS = ("entropy_correction",)  # neural: q_sum / q_init take entropy_correction


def learner_checks(cfg) -> dict:
    """What every loaded sub-policy must share with the learner: its discount, and its temperature where the
    learner's is fixed (a learned temperature moves during training; the discount and the observation layout are
    always checked). Keyword arguments of :func:`~blend_rl.neural.checkpoint.load_policy`, which refuses a mismatch
    naming both values."""
    algo = cfg.algo
    checks = {"gamma": float(algo.gamma)}
    if algo.get("alpha") is not None and not algo.get("learn_alpha", False):
        checks["alpha"] = float(algo.alpha)
    return checks


def check_neural_options(sh) -> None:
    """Refuse the shaping options that the neural run's mode does not read (they would silently do nothing).

    ``entropy_correction`` is implemented for the neural zero-shot ``q_sum`` (:func:`make_composed_policy`) and the
    warm start ``q_init`` (:func:`make_q_prior`); ``weights`` / ``scale_fade`` for the potentials ``value`` /
    ``value_corrected`` (:func:`make_value_shaping`)."""
    modes = list(sh.modes) if sh.get("modes") is not None else []
    check_fade(sh.get("scale_fade"))
    for key in ("weights", "scale_fade"):
        value = sh.get(key)
        if value is not None and (len(modes) != 1 or modes[0] not in WEIGHTED):
            raise ValueError(
                f"shaping.{key}={_plain(value)} applies to the potentials {list(WEIGHTED)}, but "
                f"shaping.modes={modes}: use one of them, or drop shaping.{key} (null)"
            )
    for key in TABULAR_ONLY_OPTIONS:
        value = sh.get(key)
        if key == "entropy_correction" and modes in (["q_sum"], ["q_init"]):
            continue
        if value is not None and value is not False:
            off = "false" if key == "entropy_correction" else "null"
            where = "the tabular learner (experiment=taxi_blend)" + (
                " and the neural q_sum / q_init" if key == "entropy_correction" else ""
            )
            raise ValueError(
                f"shaping.{key}={value} is implemented for {where} only; drop it for this neural run ({off})"
            )


def _plain(value):
    """A config value as plain Python (a ListConfig prints as a list)."""
    return OmegaConf.to_container(value) if OmegaConf.is_config(value) else value


def make_composed_policy(cfg, mode: str, *, env_signature: dict | None, load_policy, device: str = "cpu"):
    """The zero-shot :class:`ComposedPolicy` of ``shaping.subpolicies`` (``q_sum`` / ``max_q``); with
    ``shaping.entropy_correction=true`` (``q_sum``) it also loads ``shaping.zero_reward``, every policy checked
    against the learner's discount (and fixed temperature) and the env's layout."""
    sh = cfg.shaping
    check_neural_options(sh)
    runs = _subpolicy_runs(sh)
    correct = bool(sh.get("entropy_correction", False))
    if correct and sh.get("zero_reward") is None:
        raise ValueError(
            "shaping.entropy_correction=true needs shaping.zero_reward: the run folder of a policy "
            "trained on the zero reward on this env (`python train.py experiment=sac_gym env=<env> "
            "env.subreward=zero`), or shaping.entropy_correction=false"
        )
    policies = [load_policy(r, device, signature=env_signature, **learner_checks(cfg)) for r in runs]
    zero = load_policy(sh.zero_reward, device, signature=env_signature, **learner_checks(cfg)) if correct else None
    return ComposedPolicy(policies, mode, n_candidates=int(sh.get("n_samples", 4)), zero_policy=zero)


def load_subpolicies(cfg, *, env_signature: dict | None, load_policy, device: str = "cpu") -> list:
    """The frozen sub-policies of ``shaping.subpolicies``, each checked against the learner's discount (and fixed
    temperature) and the env's layout (``shaping=gpi``: :func:`blend_rl.neural.gpi.make_gpi_policy`)."""
    check_neural_options(cfg.shaping)
    runs = _subpolicy_runs(cfg.shaping)
    return [load_policy(r, device, signature=env_signature, **learner_checks(cfg)) for r in runs]


def _subpolicy_runs(sh) -> list:
    runs = sh.get("subpolicies")
    if runs is None or isinstance(runs, str) or not isinstance(runs, (list, tuple, ListConfig)) or not runs:
        raise ValueError(SUBPOLICIES_NEEDED)
    return list(runs)


WARM_STARTS = ("q_init", "gpi_init")  # the modes whose learner's critic is a residual over a frozen prior


def check_prior_fade(cfg) -> tuple[int, int] | None:
    """``shaping.prior_fade`` of a warm start (``q_init`` / ``gpi_init``) as ``(start, end)``, or None; refused for
    every other mode (it would do nothing) and, with ``algo=soft_q``, for a multi-process collector."""
    sh = cfg.shaping
    modes = list(sh.modes) if sh.get("modes") is not None else ["none"]
    fade = sh.get("prior_fade")
    if fade is None:
        return None
    if len(modes) != 1 or modes[0] not in WARM_STARTS:
        raise ValueError(
            f"shaping.prior_fade={fade} fades the warm start, but shaping.modes={modes}: use "
            f"shaping=q_init or shaping=gpi_init, or drop shaping.prior_fade (null)"
        )
    fade = check_fade(fade, "shaping.prior_fade")
    collector = cfg.get("collector")
    if (
        fade is not None
        and cfg.algo.name == "soft_q"
        and collector is not None
        and (int(collector.num_workers) > 1 or collector.get("backend", "local") != "local")
    ):
        # soft-Q acts through the prior; collector worker processes hold copies whose weight would not follow
        raise ValueError(
            "shaping.prior_fade with algo=soft_q needs the single-process collector (collector=single): "
            "worker processes act with copies of the prior whose weight would not fade"
        )
    return fade


def make_q_prior(cfg, *, env_signature: dict | None, load_policy, device: str = "cpu") -> SumQPrior | None:
    """The warm start's critic prior ``sum_i Q_i`` for ``shaping=q_init``, else None.

    Each sub-policy must fit the env (signature), the learner's algorithm and its discount (``Q_i`` is a sum of
    discounted rewards: at another ``gamma`` it is on another scale). ``shaping.prior_fade`` sets its fade
    (:class:`SumQPrior`); it is refused for every other mode, where it would do nothing. ``load_policy``: what
    loads a sub-policy's run folder (:func:`blend_rl.neural.saved_policy.load_policy`; shaping sits below neural).
    """
    sh = cfg.get("shaping")
    if sh is None:
        return None
    modes = list(sh.modes) if sh.get("modes") is not None else ["none"]
    fade = check_prior_fade(cfg)
    if modes != ["q_init"]:  # gpi_init: blend_rl.neural.gpi.make_gpi_prior (it fits critics first)
        return None
    check_neural_options(sh)
    zero = None
    if sh.get("entropy_correction", False):
        if sh.get("zero_reward") is None:
            raise ValueError(
                "shaping.entropy_correction=true needs shaping.zero_reward: the run folder of a policy "
                "trained on the zero reward on this env (`python train.py experiment=sac_gym env=<env> "
                "env.subreward=zero`), or shaping.entropy_correction=false"
            )
        zero = load_policy(sh.zero_reward, device, algo=cfg.algo.name, signature=env_signature, **learner_checks(cfg))
    return SumQPrior(
        [
            load_policy(r, device, algo=cfg.algo.name, signature=env_signature, **learner_checks(cfg))
            for r in _subpolicy_runs(sh)
        ],
        fade=fade,
        zero_policy=zero,
    )


def make_value_shaping(cfg, *, env_signature: dict | None, load_policy, device: str = "cpu"):
    """``(train-env transforms, replay-buffer transform)`` for ``cfg.shaping``; ``(None, None)`` for ``none``.

    ``shaping.where=env``: the :class:`ValueShaping` in the env, and with ``shaping.scale_fade`` a
    :class:`FadeOnSample` for the buffer (stored terms rescaled to the scale of now); ``replay``: the
    :class:`ValueShaping` on the buffer only.

    ``load_policy``: what loads a sub-policy's run folder (:func:`blend_rl.neural.saved_policy.load_policy`)."""
    sh = cfg.get("shaping")
    modes = list(sh.modes) if sh is not None and sh.get("modes") is not None else ["none"]
    if sh is not None:
        check_neural_options(sh)
    if modes == ["none"]:
        return None, None
    if len(modes) != 1:
        raise ValueError(
            f"shaping.modes={modes}: a neural run trains one learner; pick one mode (e.g. shaping=value) "
            "and sweep modes with -m shaping=none,value,value_corrected,log_policy,advantage,q_init"
        )
    mode = modes[0]
    check_modes(modes, "neural")
    if mode not in NEURAL_MODES:
        raise ValueError(
            f"shaping mode {mode!r} is not available for neural runs yet; use one of {['none', *NEURAL_MODES]}"
        )
    runs = _subpolicy_runs(sh)
    if mode in WARM_STARTS:  # a warm start, not a reward transform: make_q_prior / make_gpi_prior build it
        return None, None
    weights = check_weights(sh.get("weights"), len(runs))
    beta = None if weights is None else [float(b) for b in weights]
    fade = check_fade(sh.get("scale_fade"))
    collector = cfg.get("collector")
    if (
        fade is not None
        and sh.get("where", "env") == "env"
        and collector is not None
        and (int(collector.num_workers) > 1 or collector.get("backend", "local") != "local")
    ):
        raise ValueError(
            "shaping.scale_fade with shaping.where=env needs the single-process collector (collector=single): "
            "worker processes shape with copies whose scale would not fade; or shape on replay (shaping.where=replay)"
        )
    where = sh.get("where", "env")
    if where not in WHERE:
        raise ValueError(f"shaping.where={where!r}; choose one of {list(WHERE)}")
    k = int(sh.get("n_samples", 4))
    policies = [load_policy(r, device, signature=env_signature, **learner_checks(cfg)) for r in runs]
    values = [soft_value_of(p, k) for p in policies]
    zero = zero_policy = None
    if mode == "value_corrected":
        if sh.get("zero_reward") is None:
            raise ValueError(
                "shaping=value_corrected needs shaping.zero_reward: the run folder of a policy trained on "
                "the zero reward on this env (`python train.py experiment=sac_gym env=<env> "
                "env.subreward=zero`)"
            )
        zero_policy = load_policy(sh.zero_reward, device, signature=env_signature, **learner_checks(cfg))
        zero = soft_value_of(zero_policy, k)
    fused = None
    if mode != "log_policy":  # Phi (advantage: sum_i V_i) in one batched pass (SAC sub-policies of one architecture)
        extra = [zero_policy] if zero_policy is not None else []
        b = beta or [1.0] * len(policies)
        coefs = b + [-(sum(b) - 1.0)] * len(extra)  # value_corrected: - (sum_i beta_i - 1) V_0
        fused = fused_potential(policies + extra, coefs, k)
    transform = ValueShaping(
        values,
        gamma=float(cfg.algo.gamma),
        mode=mode,
        zero_value=zero,
        potential_fn=fused,
        weights=beta,
        fade=None if fade is None else PotentialFade(*fade),
    )
    if where == "replay":
        return None, transform
    # in the env with a fade: the buffer rescales every sample to the scale of now (the run ends on the unshaped task)
    return [transform], (None if transform.fade is None else FadeOnSample(transform.fade))
