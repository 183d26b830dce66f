"""Neural generalised policy improvement (blend_rl/neural/gpi.py, GPIPolicy): the per-sub-reward critics of a frozen
sub-policy converge to known values, the GPI policy picks the best candidate under max_i Q^{pi_i}_r, refusals, and
a tiny shaping=gpi run on Pusher."""

from pathlib import Path

import pytest
import torch
from conftest import TINY_PUSHER, TINY_TAXI_BUDGET, compose_config, frozen_policy

from blend_rl.neural.gpi import SuccessorCritics, Transitions, check_policies, fit_successor_critics
from blend_rl.neural.networks import make_actor
from blend_rl.run import BlendError, run
from blend_rl.shaping.baselines import GPIPolicy

torch.set_num_threads(1)
SIG = {
    "observation_key": "observation",
    "observation_dim": 1,
    "action_kind": "continuous",
    "action_dim": 2,
    "action_low": [-1.0, -1.0],
    "action_high": [1.0, 1.0],
}


def sac_policy(seed=0, alpha=0.2, gamma=0.5, sig=SIG):
    """A frozen SAC policy (a real TanhNormal actor of random weights), as load_policy would rebuild it."""
    torch.manual_seed(seed)
    actor = make_actor(sig, [8], "tanh").eval().requires_grad_(False)
    return frozen_policy("sac", sig, [], actor=actor, alpha=alpha, gamma=gamma)


def soft_q_policy(q_table, alpha=0.5, gamma=0.8):
    """A frozen soft-Q policy on one-hot states whose Q-net is the table ``q_table`` (S, A)."""
    S, A = q_table.shape
    net = torch.nn.Linear(S, A, bias=False)
    with torch.no_grad():
        net.weight.copy_(q_table.T)
    sig = {"observation_key": "observation", "observation_dim": S, "action_kind": "discrete", "n_actions": A}
    return frozen_policy("soft_q", sig, [net], alpha=alpha, gamma=gamma)


def test_sac_successor_critics_converge_to_the_closed_form():
    """One non-terminal state, cumulants c_1 = a_0 and c_2 = -a_1^2 from off-policy (uniform) actions: for the
    frozen policy pi, Psi_1(a) = a_0 + g E_pi[a_0], Psi_2(a) = -a_1^2 + g E_pi[-a_1^2] and
    H = g E_pi[-alpha log pi] with g = gamma / (1 - gamma) (expectations from 200k samples of pi)."""
    pol = sac_policy(alpha=1.0)  # an entropy term well above the tolerance
    gamma, n = 0.5, 4096
    gen = torch.Generator().manual_seed(1)
    a = 2 * torch.rand(n, 2, generator=gen) - 1
    obs = torch.ones(n, 1)
    data = Transitions(
        obs=obs,
        action=a,
        cumulants=torch.stack([a[:, 0], -(a[:, 1] ** 2)], -1),
        next_obs=obs,
        terminated=torch.zeros(n, dtype=torch.bool),
    )
    (critics,), stats = fit_successor_critics(
        [pol], data, gamma=gamma, steps=1500, batch_size=256, hidden=[32, 32], lr=3e-3, tau=0.05, n_samples=16, seed=0
    )
    torch.manual_seed(2)
    s = pol.sample(torch.ones(1), 200_000)  # (M, 2)
    g = gamma / (1 - gamma)
    e0, e1 = s[:, 0].mean(), (-(s[:, 1] ** 2)).mean()
    ent = (-pol.alpha * pol.log_prob(torch.ones(1, 1).expand(len(s), 1), s)).mean()
    grid = torch.stack(
        torch.meshgrid(torch.linspace(-0.9, 0.9, 7), torch.linspace(-0.9, 0.9, 7), indexing="ij"), -1
    ).reshape(-1, 2)
    got = critics(torch.ones(len(grid), 1), grid)  # (3, G)
    want = torch.stack([grid[:, 0] + g * e0, -(grid[:, 1] ** 2) + g * e1, (g * ent).expand(len(grid))])
    assert g * ent > 0.3 and stats["loss"][0] == stats["loss"][0]  # a finite last TD error (noisy targets)
    torch.testing.assert_close(got, want, atol=0.06, rtol=0.0)
    # the task value counts the entropy term once: Psi_1 + Psi_2 + H
    torch.testing.assert_close(critics.task_value(torch.ones(len(grid), 1), grid), want.sum(0), atol=0.12, rtol=0.0)
    # deterministic given the seed
    (again,), _ = fit_successor_critics(
        [pol], data, gamma=gamma, steps=1500, batch_size=256, hidden=[32, 32], lr=3e-3, tau=0.05, n_samples=16, seed=0
    )
    torch.testing.assert_close(again(torch.ones(len(grid), 1), grid), got, atol=0.0, rtol=0.0)


def test_soft_q_successor_critics_match_exact_policy_evaluation():
    """A 3-state chain (0 -> 1 -> 2, action 1 stays, state 2 terminal-bound: every action from 2 terminates), two
    cumulants; the critics match the linear-system evaluation of the Boltzmann policy of a fixed Q-table."""
    S, A, gamma, alpha = 3, 2, 0.8, 0.5
    q_table = torch.tensor([[0.0, 1.0], [0.5, -0.5], [0.2, 0.0]])
    pol = soft_q_policy(q_table, alpha, gamma)
    nxt = torch.tensor([[1, 0], [2, 1], [2, 2]])  # next state of (s, a)
    term = torch.tensor([[False, False], [False, False], [True, True]])
    cum = torch.tensor([[[1.0, 0.0], [0.0, 0.0]], [[0.0, 2.0], [0.0, -1.0]], [[3.0, 0.0], [1.0, 1.0]]])  # (S, A, C)
    # exact: Psi(s, a) = c + gamma (1 - term) sum_a' pi(a'|s') Psi(s', a'); H likewise with the entropy bonus
    logp = torch.log_softmax(q_table / alpha, -1)
    pi = logp.exp()
    P = torch.zeros(S * A, S * A)
    for s in range(S):
        for a in range(A):
            if not term[s, a]:
                P[s * A + a, nxt[s, a] * A : (nxt[s, a] + 1) * A] = pi[nxt[s, a]]
    ent_next = torch.tensor(
        [
            0.0 if term[s, a] else float(-alpha * (pi[nxt[s, a]] * logp[nxt[s, a]]).sum())
            for s in range(S)
            for a in range(A)
        ]
    )
    rhs = torch.cat([cum.reshape(S * A, 2), gamma * ent_next[:, None]], -1)
    exact = torch.linalg.solve(torch.eye(S * A) - gamma * P, rhs).T.reshape(3, S, A)
    # data: every (s, a) once per copy, off-policy (uniform over actions)
    s_idx = torch.arange(S).repeat_interleave(A).repeat(64)
    a_idx = torch.arange(A).repeat(S).repeat(64)
    eye = torch.eye(S)
    data = Transitions(
        obs=eye[s_idx],
        action=a_idx,
        cumulants=cum[s_idx, a_idx],
        next_obs=eye[nxt[s_idx, a_idx]],
        terminated=term[s_idx, a_idx],
    )
    (critics,), _ = fit_successor_critics(
        [pol], data, gamma=gamma, steps=2000, batch_size=64, hidden=[32], lr=3e-3, tau=0.05, seed=0
    )
    got = critics.all_actions(eye)  # (3, S, A)
    torch.testing.assert_close(got, exact, atol=0.05, rtol=0.0)
    torch.testing.assert_close(critics.task_value(eye), exact.sum(0), atol=0.1, rtol=0.0)


def _linear_critics(sig, weights, bias):
    """SuccessorCritics whose nets are single linear layers with the given (C + 1, n_out, n_in) weights."""
    c = SuccessorCritics(sig, len(weights) - 1, hidden=[])
    with torch.no_grad():
        for net, w, b in zip(c.nets, weights, bias):
            lin = [m for m in net.modules() if isinstance(m, torch.nn.Linear)]
            assert len(lin) == 1
            lin[0].weight.copy_(w)
            lin[0].bias.copy_(b)
    return c.eval().requires_grad_(False)


def test_gpi_policy_picks_the_candidate_of_the_highest_max_q():
    """Hand-built linear critics Q^{pi_1}_r = a_0 + a_1 (+ 0.3 from H), Q^{pi_2}_r = -2 a_0: GPI scores each
    candidate by the larger of the two and picks the best; the policy differs from a rule on either critic alone."""
    p1, p2 = sac_policy(0), sac_policy(1)
    zero = torch.zeros(1, 3)
    c1 = _linear_critics(
        SIG,
        [torch.tensor([[0.0, 1.0, 0.0]]), torch.tensor([[0.0, 0.0, 1.0]]), zero],
        [torch.zeros(1), torch.zeros(1), torch.tensor([0.3])],
    )
    c2 = _linear_critics(SIG, [torch.tensor([[0.0, -2.0, 0.0]]), zero, zero], [torch.zeros(1)] * 3)
    gpi = GPIPolicy([p1, p2], [c1, c2], n_candidates=8)
    obs = torch.ones(32, 1)
    torch.manual_seed(5)
    act = gpi.act(obs)
    torch.manual_seed(5)
    cands = gpi.candidates(obs)  # the same candidates (same seed)
    assert cands.shape == (2 * 9, 32, 2)
    score = torch.maximum(cands[..., 0] + cands[..., 1] + 0.3, -2 * cands[..., 0])
    best = score.argmax(0)
    torch.testing.assert_close(act, cands[best, torch.arange(32)])
    assert (best != (cands[..., 0] + cands[..., 1]).argmax(0)).any() or (best != (-2 * cands[..., 0]).argmax(0)).any()
    # discrete: argmax_a max_i Q^{pi_i}_r(s, a) exactly
    dsig = {"observation_key": "observation", "observation_dim": 2, "action_kind": "discrete", "n_actions": 3}
    d1 = _linear_critics(
        dsig, [torch.tensor([[1.0, 0], [0, 0], [0, 0]]), torch.zeros(3, 2)], [torch.zeros(3), torch.zeros(3)]
    )  # Q1(s0) = [1, 0, 0], Q1(s1) = 0
    d2 = _linear_critics(
        dsig, [torch.tensor([[0.0, 0], [0, 2], [0.5, 0]]), torch.zeros(3, 2)], [torch.zeros(3), torch.zeros(3)]
    )  # Q2(s0) = [0, 0, 0.5], Q2(s1) = [0, 2, 0]
    sq = soft_q_policy(torch.zeros(2, 3))
    dgpi = GPIPolicy([sq, sq], [d1, d2])
    assert dgpi.act(torch.eye(2)).tolist() == [0, 1]


def test_bad_input_is_refused_in_one_line():
    data = Transitions(
        obs=torch.ones(4, 1),
        action=torch.zeros(4, 2),
        cumulants=torch.zeros(4, 1),
        next_obs=torch.ones(4, 1),
        terminated=torch.zeros(4, dtype=torch.bool),
    )
    with pytest.raises(ValueError, match="needs at least one sub-policy"):
        fit_successor_critics([], data, gamma=0.5, steps=1)
    with pytest.raises(ValueError, match=r"gamma=0\.99, but the sub-policies were trained with gamma=\[0\.5\]"):
        check_policies([sac_policy()], 0.99)
    with pytest.raises(ValueError, match=r"one temperature, but the sub-policies were trained at alpha=\[0\.2, 0\.1\]"):
        check_policies([sac_policy(alpha=0.2), sac_policy(alpha=0.1)], 0.5)
    with pytest.raises(ValueError, match="at least one sub-policy"):
        GPIPolicy([], [])
    with pytest.raises(BlendError, match="shaping.subpolicies"):
        run(
            compose_config(["experiment=sac_gym", "env=pusher", "shaping=gpi", "progress=false"]),
            run_dir=Path("/tmp") / "gpi_refused_never_written",
        )


TINY = list(TINY_PUSHER)


@pytest.mark.slow
def test_gpi_end_to_end_on_pusher(tmp_path):
    """Two tiny SAC sub-policies (reach, push), then shaping=gpi: critics fitted on the frames it collects (its
    cost in metrics.json), evaluated zero-shot; a sub-policy of another discount is refused naming both values."""
    for name in ("reach", "push"):
        run(compose_config(TINY + [f"env.subreward={name}"]), run_dir=tmp_path / name)
    subs = f"[{tmp_path / 'reach'},{tmp_path / 'push'}]"
    over = TINY + [
        "shaping=gpi",
        f"shaping.subpolicies={subs}",
        "shaping.gpi_frames=60",
        "shaping.gpi_steps=20",
        "shaping.gpi_batch_size=16",
        "shaping.gpi_hidden=[16]",
    ]
    metrics = run(compose_config(over), run_dir=tmp_path / "gpi")
    assert metrics["frames"] == 60 and metrics["updates"] == 40
    assert metrics["zero_shot"]["gpi"]["cumulants"] == ["reach", "push"]
    entry = metrics["modes"]["gpi"]
    assert entry["final_return"] == entry["auc"] and entry["final_return"] < 0
    rows = (tmp_path / "gpi" / "curves.csv").read_text().splitlines()
    assert rows[0] == "mode,frame,return" and rows[1].startswith("gpi,60,")
    with pytest.raises(BlendError, match="gamma="):
        run(compose_config(over + ["algo.gamma=0.9"]), run_dir=tmp_path / "bad")


@pytest.mark.slow
def test_gpi_end_to_end_on_taxi_soft_q(tmp_path):
    """The discrete path: two tiny soft-Q sub-policies on one-hot Taxi (walls, task), then shaping=gpi (exact
    expectation over next actions, argmax over all actions)."""
    tiny = ["experiment=sac_gym", "algo=soft_q", "env=taxi_onehot", *TINY_TAXI_BUDGET]
    for name in ("walls", "task"):
        run(compose_config(tiny + [f"env.subreward={name}"]), run_dir=tmp_path / name)
    metrics = run(
        compose_config(
            tiny
            + [
                "shaping=gpi",
                f"shaping.subpolicies=[{tmp_path / 'walls'},{tmp_path / 'task'}]",
                "shaping.gpi_frames=50",
                "shaping.gpi_steps=10",
                "shaping.gpi_batch_size=16",
            ]
        ),
        run_dir=tmp_path / "gpi",
    )
    assert metrics["frames"] == 50 and metrics["updates"] == 20
    assert metrics["zero_shot"]["gpi"]["cumulants"] == ["walls", "task"]
    assert all(x == x for x in metrics["zero_shot"]["gpi"]["loss"])  # finite TD errors
    rows = (tmp_path / "gpi" / "curves.csv").read_text().splitlines()
    assert rows[1:] == [
        f"gpi,50,{metrics['modes']['gpi']['final_return']}",
        f"gpi,120,{metrics['modes']['gpi']['final_return']}",
    ]
