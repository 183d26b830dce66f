"""The soft value / soft log-policy (:mod:`blend_rl.shaping.values`): its numbers, and that it is their only home."""

from __future__ import annotations

import ast
import math
from pathlib import Path

import numpy as np
import pytest
import torch

from blend_rl.shaping.values import log_policy, policy, soft_value

PACKAGE = Path(__file__).resolve().parents[1] / "blend_rl"
HOME = PACKAGE / "shaping" / "values.py"
#: Reductions that make a soft value or a Boltzmann (log-)policy when applied to ``Q / alpha``.
SOFT_OPS = {"logsumexp", "log_softmax", "softmax", "_logsumexp"}


def _mentions_alpha(node: ast.AST) -> bool:
    return any(
        (isinstance(n, ast.Name) and "alpha" in n.id.lower()) or (isinstance(n, ast.Attribute) and "alpha" in n.attr)
        for n in ast.walk(node)
    )


def soft_formulas(source: str) -> list[tuple[int, str]]:
    """``(line, what)`` for every soft value / log-policy written out in ``source``: a ``logsumexp``,
    ``log_softmax`` or ``softmax`` call whose argument is divided by a temperature named ``*alpha*``, or a
    function of its own named ``*logsumexp*``. A ``logsumexp`` of anything else (the drum kit's mixture of ProMP
    likelihoods, the trajectory objective) is not one."""
    out = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef) and "logsumexp" in node.name.lower():
            out.append((node.lineno, f"def {node.name}"))
        if not isinstance(node, ast.Call) or not node.args:
            continue
        func = node.func
        name = func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", "")
        arg = node.args[0]
        if name in SOFT_OPS and isinstance(arg, ast.BinOp) and isinstance(arg.op, ast.Div):
            if _mentions_alpha(arg.right):
                out.append((node.lineno, f"{name}(... / {ast.unparse(arg.right)})"))
    return out


def test_the_checker_sees_the_old_copies_and_not_the_drum_mixtures():
    old = """
def _logsumexp(x):
    return x
def f(q, alpha, self, lp, logs):
    a = alpha * torch.logsumexp(q / alpha, dim=-1)
    b = torch.log_softmax(self.q_all(obs) / self.alpha, dim=-1)
    c = torch.softmax(q / self.alpha, -1)
    d = torch.logsumexp(lp, dim=1)  # trajopt: ProMP likelihoods
    e = torch.logsumexp(torch.stack(logs, dim=0), dim=0)  # skills: a mixture
    g = torch.softmax(q / self.temperature, dim=-1)  # exploration temperature, not the soft policy
"""
    assert sorted(line for line, _ in soft_formulas(old)) == [2, 5, 6, 7]


def test_soft_value_and_log_policy_live_only_in_values_py():
    found = [
        f"{path.relative_to(PACKAGE.parent)}:{line}: {what}"
        for path in sorted(PACKAGE.rglob("*.py"))
        if path != HOME
        for line, what in soft_formulas(path.read_text())
    ]
    assert not found, "write these through blend_rl.shaping.values (soft_value / log_policy / policy):\n" + "\n".join(
        found
    )
    assert soft_formulas(HOME.read_text()), "values.py itself must hold the formulas the checker looks for"


@pytest.mark.parametrize("alpha", [0.05, 0.5, 2.0])
def test_soft_value_matches_the_definition(alpha):
    q = torch.tensor([[1.0, 2.0, 3.0], [-5.0, 0.0, 40.0]], dtype=torch.float64)
    # the definition, shifted by the row's max only to stay inside float range
    want = torch.tensor(
        [max(row) + alpha * math.log(sum(math.exp((x - max(row)) / alpha) for x in row)) for row in q.tolist()],
        dtype=torch.float64,
    )
    torch.testing.assert_close(soft_value(q, alpha), want)
    np.testing.assert_allclose(soft_value(q.numpy(), alpha), want.numpy(), rtol=1e-12)


def test_soft_value_is_above_the_max_by_at_most_alpha_log_a_and_tends_to_it():
    q = torch.randn(64, 6, generator=torch.Generator().manual_seed(0), dtype=torch.float64) * 10
    top = q.max(-1).values
    for alpha in (1.0, 0.1, 1e-3):
        v = soft_value(q, alpha)
        assert torch.all(v >= top - 1e-12) and torch.all(v <= top + alpha * math.log(6) + 1e-12)
    torch.testing.assert_close(soft_value(q, 1e-6), top, atol=1e-5, rtol=0)
    assert torch.equal(soft_value(q, 0), top) and torch.equal(soft_value(q, 0.0), top)
    np.testing.assert_array_equal(soft_value(q.numpy(), 0), top.numpy())


def test_log_policy_is_normalised_and_is_q_minus_v_over_alpha():
    q = torch.randn(5, 4, 7, generator=torch.Generator().manual_seed(1), dtype=torch.float64)
    for alpha in (0.01, 0.3, 5.0):
        logp = log_policy(q, alpha)
        torch.testing.assert_close(logp.exp().sum(-1), torch.ones(5, 4, dtype=q.dtype))
        torch.testing.assert_close(logp, (q - soft_value(q, alpha)[..., None]) / alpha)
        torch.testing.assert_close(policy(q, alpha), logp.exp())
        np.testing.assert_allclose(log_policy(q.numpy(), alpha), logp.numpy(), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(policy(q.numpy(), alpha), logp.exp().numpy(), rtol=1e-12)
    # another axis: the reduction follows dim
    torch.testing.assert_close(log_policy(q, 0.3, dim=1).exp().sum(1), torch.ones(5, 7, dtype=q.dtype))
    assert soft_value(q.numpy(), 0.3, dim=0).shape == (4, 7)


def test_log_policy_does_not_underflow_at_low_temperature():
    q = torch.tensor([0.0, 1.0, 2.0])
    logp = log_policy(q, 1e-3)  # softmax would give exactly 0 and log(0) = -inf
    assert torch.isfinite(logp).all() and logp[-1] == 0
    assert np.isfinite(log_policy(q.numpy(), 1e-3)).all()


def test_tensor_alpha_keeps_the_graph():
    alpha = torch.tensor(0.5, requires_grad=True)
    q = torch.tensor([[1.0, 2.0]])
    soft_value(q, alpha).sum().backward()
    assert alpha.grad is not None and torch.isfinite(alpha.grad)


@pytest.mark.parametrize("fn", [log_policy, policy])
def test_greedy_temperature_is_refused_for_the_policy(fn):
    with pytest.raises(ValueError, match=r"alpha > 0 \(got 0\).*use a positive algo.alpha"):
        fn(torch.zeros(3), 0)
    with pytest.raises(ValueError, match="alpha >= 0"):
        soft_value(torch.zeros(3), -1.0)
