"""The composition modes: one registry that the tabular learner, the neural learner, the configs and the report read.

A mode turns sub-policies (each trained on one sub-reward ``r_i`` at temperature ``alpha``) into a way to solve the
task ``r = sum_i r_i``. Each :class:`Mode` says what it needs and how it acts:

* ``kind``: ``baseline`` (``none``: nothing from the sub-policies), ``potential`` (a potential ``Phi(s)`` shapes the
  reward, ``r + gamma Phi(s') - Phi(s)``: keeps the optimal policy), ``reward`` (the sub-policies *replace* the
  reward), ``warm_start`` (the learner's Q starts from the composed prior and learns on ``r``) or ``zero_shot`` (act
  on the composed prior, no learning);
* ``needs``: ``subpolicies`` (their soft Q-tables / critics), ``zero`` (the zero-reward soft value ``V_0`` / ``Q_0``,
  the entropy bonus alone), ``evaluations`` (every sub-policy evaluated on every sub-reward,
  ``Q^{pi_i}_{r_j}``: the successor-feature values GPI needs);
* ``tabular`` / ``neural``: where it is implemented.

Adding a mode: a :class:`Mode` entry here, one ``conf/shaping/<name>.yaml``, and its rule in the learner(s) that
claim it (``blend_rl/shaping/potentials.py`` for the tabular learner, ``blend_rl/shaping/factory.py`` and
``blend_rl/shaping/baselines.py`` for the neural one).

``shaping.entropy_correction=true`` turns the prior of ``q_init`` / ``q_sum`` into ``sum_i Q_i - (n - 1) Q_0``
(:data:`CORRECTABLE`): every ``Q_i`` carries its own entropy bonus, the plain sum counts it ``n`` times.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

KINDS = ("baseline", "potential", "reward", "warm_start", "zero_shot")
NEEDS = ("subpolicies", "zero", "evaluations")


@dataclass(frozen=True)
class Mode:
    name: str
    kind: str
    needs: tuple[str, ...]
    tabular: bool
    neural: bool
    keeps_optimal_policy: bool  # the learner's optimum is the task's (potentials; warm starts only re-initialise)
    description: str

    @property
    def learns(self) -> bool:
        return self.kind != "zero_shot"


_ENTRIES = (
    Mode("none", "baseline", (), True, True, True, "the env reward r (learning from scratch)"),
    Mode(
        "value",
        "potential",
        ("subpolicies",),
        True,
        True,
        True,
        "r + gamma Phi(s') - Phi(s) with Phi = sum_i beta_i V_i (thesis Eq. 4.5; beta_i = shaping.weights, default 1)",
    ),
    Mode(
        "value_corrected",
        "potential",
        ("subpolicies", "zero"),
        True,
        True,
        True,
        "the same with Phi = sum_i beta_i V_i - (sum_i beta_i - 1) V_0: each V_i carries its own entropy bonus, "
        "the plain sum counts it sum_i beta_i times, V_0 (zero reward) is the bonus alone",
    ),
    Mode(
        "log_policy",
        "reward",
        ("subpolicies",),
        True,
        True,
        False,
        "alpha sum_i log pi_i(a|s) = sum_i (Q_i - V_i) in place of r (thesis Eq. 4.4)",
    ),
    Mode(
        "advantage",
        "reward",
        ("subpolicies",),
        False,
        True,
        False,
        "sum_i (Q_i(s, a) - V_i(s)) through SAC critics in place of r (Eq. 4.4; neural SAC only: for a tabular "
        "soft-Q sub-policy it is log_policy exactly)",
    ),
    Mode(
        "q_init",
        "warm_start",
        ("subpolicies",),
        True,
        True,
        True,
        "r, learning warm-started from Q = sum_i Q_i (entropy_correction: - (n-1) Q_0)",
    ),
    Mode(
        "gpi_init",
        "warm_start",
        ("subpolicies", "evaluations"),
        True,
        True,
        True,
        "r, learning warm-started from Q = max_i Q^{pi_i}_r, the GPI task values (the successor values gpi acts "
        "on; neural: critics fitted as for gpi, a residual over them as in q_init, shaping.prior_fade)",
    ),
    Mode(
        "q_sum",
        "zero_shot",
        ("subpolicies",),
        True,
        True,
        False,
        "act by sum_i Q_i (Haarnoja et al. 2018; entropy_correction: - (n-1) Q_0), no learning",
    ),
    Mode(
        "max_q",
        "zero_shot",
        ("subpolicies",),
        True,
        True,
        False,
        "act by max_i Q_i, each sub-policy's value on its OWN sub-reward (not GPI: the values are on different "
        "rewards)",
    ),
    Mode(
        "gpi",
        "zero_shot",
        ("subpolicies", "evaluations"),
        True,
        True,
        False,
        "generalised policy improvement (Barreto et al. 2017; max-ent: Hunt et al. 2019): act by "
        "max_i Q^{pi_i}_r, every sub-policy evaluated on the TASK reward, Q^{pi_i}_r = sum_j Q^{pi_i}_{r_j} + "
        "its entropy term once (neural: critics per sub-reward fitted off-policy, shaping.gpi_frames / "
        "gpi_steps; SAC: best of n_samples candidates per sub-policy)",
    ),
)

REGISTRY: dict[str, Mode] = {m.name: m for m in _ENTRIES}
CORRECTABLE = ("q_init", "q_sum")  # shaping.entropy_correction applies to these
WEIGHTED = ("value", "value_corrected")  # shaping.weights / shaping.scale_fade apply to these

TABULAR_MODES = tuple(m.name for m in _ENTRIES if m.tabular)
NEURAL_MODES = tuple(m.name for m in _ENTRIES if m.neural)


def modes_of(kind: str, where: str = "tabular") -> tuple[str, ...]:
    """Names of the modes of one ``kind`` implemented ``where`` (``tabular`` or ``neural``)."""
    if kind not in KINDS:
        raise ValueError(f"unknown mode kind {kind!r}; kinds are {list(KINDS)}")
    return tuple(m.name for m in _ENTRIES if m.kind == kind and getattr(m, where))


def learning_modes(where: str = "tabular") -> tuple[str, ...]:
    return tuple(m.name for m in _ENTRIES if m.learns and getattr(m, where))


def zero_shot_modes(where: str = "tabular") -> tuple[str, ...]:
    return modes_of("zero_shot", where)


def needs(mode: str, what: str) -> bool:
    """Whether ``mode`` needs ``what`` (one of :data:`NEEDS`)."""
    if what not in NEEDS:
        raise ValueError(f"unknown need {what!r}; needs are {list(NEEDS)}")
    return what in REGISTRY[mode].needs


#: The refusal of a neural run whose mode needs sub-policies but names none (validate.py, before any work; the
#: shaping factory, for in-process callers).
SUBPOLICIES_NEEDED = (
    "shaping.subpolicies must list the sub-policies' run folders for a neural run, e.g. "
    "shaping.subpolicies=[outputs/reach_run,outputs/push_run] (produce each with "
    "`python train.py experiment=sac_gym env=<env> env.subreward=<name>`)"
)


def weights_count_message(weights: Sequence, n: int) -> str | None:
    """The refusal of ``shaping.weights`` with the wrong number of entries for ``n`` sub-policies (None: it fits)."""
    if len(weights) == n:
        return None
    return (
        f"shaping.weights={list(weights)} has {len(weights)} entries for {n} sub-policies: give one per "
        f"sub-policy, in env.subrewards order"
    )


def check_modes(modes: Sequence[str], where: str = "tabular") -> list[str]:
    """Validate mode names for the ``tabular`` or ``neural`` learner; a ValueError says what is valid."""
    modes = list(modes)
    valid = TABULAR_MODES if where == "tabular" else NEURAL_MODES
    for m in modes:
        if m in REGISTRY and m not in valid:
            other = "neural" if where == "tabular" else "tabular"
            raise ValueError(
                f"shaping mode {m!r} is not available for {where} runs ({REGISTRY[m].description}; "
                f"it is implemented for {other} runs); valid {where} modes are {list(valid)}"
            )
    bad = [m for m in modes if m not in REGISTRY]
    if bad or not modes:
        raise ValueError(f"unknown shaping mode(s) {bad or '(none given)'}; valid modes are {list(valid)} ({where})")
    if len(set(modes)) != len(modes):
        raise ValueError(f"shaping.modes lists a mode twice: {modes}")
    return modes


def table_markdown(where: str | None = None) -> str:
    """The registry as a markdown table (README)."""
    rows = [
        "| mode | kind | needs | tabular | neural | keeps the optimal policy | what it does |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for m in _ENTRIES:
        if where is not None and not getattr(m, where):
            continue
        yes = lambda b: "yes" if b else "no"  # noqa: E731
        rows.append(
            f"| `{m.name}` | {m.kind} | {', '.join(m.needs) or '-'} | {yes(m.tabular)} | {yes(m.neural)} | "
            f"{yes(m.keeps_optimal_policy)} | {m.description} |"
        )
    return "\n".join(rows)


def variant_label(mode: str, shaping) -> str:
    """``mode``'s name with the shaping options that change what it computes, as tables and reports label it.

    ``+ec``: ``shaping.entropy_correction=true`` on a :data:`CORRECTABLE` mode; ``[b_1,...,b_n]``: non-unit
    ``shaping.weights`` on a :data:`WEIGHTED` one; ``~fade``: ``shaping.scale_fade`` set on a :data:`WEIGHTED` one.
    ``shaping``: the ``shaping`` config group (or any mapping with those keys; missing keys are the defaults), e.g.
    ``value`` with ``weights=[0,1]`` is ``value[0,1]``. Options a mode does not read leave its name as it is.
    """
    label = mode
    if mode in CORRECTABLE and shaping.get("entropy_correction"):
        label += "+ec"
    if mode in WEIGHTED:
        weights = shaping.get("weights")
        if weights is not None and any(float(b) != 1.0 for b in weights):
            label += "[" + ",".join(f"{float(b):g}" for b in weights) + "]"
        if shaping.get("scale_fade") is not None:
            label += "~fade"
    return label


def base_mode(label: str) -> str:
    """The registry name inside a :func:`variant_label` (``value[0,1]~fade`` -> ``value``)."""
    for mark in ("+", "[", "~"):
        label = label.split(mark, 1)[0]
    return label
