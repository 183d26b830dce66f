"""The one check of a sub-reward split: ``env.subrewards`` must partition the env's reward.

A split maps sub-reward name -> ``{reward term: weight}``. It is valid when every term it names is one of the env's
and every term's weights add up to 1 across the sub-rewards, so that the sub-rewards sum to the env reward on every
transition (the premise of every composition mode: ``r = sum_i r_i``). Terms that never reward anything (an
all-zero term of a tabular model) may be left out. Used by the tabular split (:class:`blend_rl.envs.taxi.SubRewards`)
and the neural envs (:func:`blend_rl.neural.envs.subreward_weights`). No torch.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence

__all__ = ["check_split"]


def check_split(
    split: Mapping[str, Mapping[str, float]], terms: Sequence[str], *, never_reward: Iterable[str] = ()
) -> dict[str, dict[str, float]]:
    """``split`` as plain ``{name: {term: weight}}`` floats; a ValueError naming the problem and the fix otherwise.

    Args:
        split: ``env.subrewards`` (empty: no split, nothing to check).
        terms: the env's reward-term names.
        never_reward: terms whose reward is 0 on every transition; their weights may add up to anything.
    """
    weights = {str(n): {str(t): float(w) for t, w in group.items()} for n, group in split.items()}
    for name, group in weights.items():
        unknown = sorted(set(group) - set(terms))
        if unknown:
            raise ValueError(
                f"env.subrewards.{name} uses unknown reward term(s) {unknown}; the env's terms are {list(terms)}"
            )
    skip = set(never_reward)
    totals = {t: sum(g.get(t, 0.0) for g in weights.values()) for t in terms}
    wrong = {t: w for t, w in totals.items() if abs(w - 1.0) > 1e-9 and t not in skip}
    if weights and wrong:
        raise ValueError(
            f"env.subrewards do not sum to the env reward: each reward term's weights must add up to 1 across the "
            f"sub-rewards; these do not: {wrong} (term -> total weight). Fix the weights in env.subrewards."
        )
    return weights
