"""Throughput of our SAC loop against Stable-Baselines3's SAC, same hyperparameters, HalfCheetah-v5, one core.

    python bench/sac_throughput.py [--frames 20000] [--repeats 2] [--quick] [--shaping] [--n-samples 4] [--q-init]
                                   [--device cpu|cuda] [--update-chunks 20] [--no-sb3]

Ours is the real ``blend_rl`` loop built from the Hydra config (``experiment=sac_gym env=halfcheetah``): the
collector, replay buffer, ``SACLoss`` algorithm and :func:`blend_rl.neural.loop.train`. The peer is SB3's ``SAC``
with the same settings: 2x256 ReLU MLPs, batch 256, one update per frame, lr 3e-4, gamma 0.99, tau 0.005, fixed
alpha 0.2 (``ent_coef=0.2``), buffer 1e6. Each run first collects ``--warmup`` uniformly random frames and does a
few hundred updates (not timed), then the next ``--frames`` frames (with their updates) are timed. The two sides
alternate (A B A B ...) so that drift of a shared machine cancels; the medians are compared.

``--shaping`` adds a second comparison (ours with ``shaping=value`` on two frozen SAC sub-policies of fresh 2x256
networks, saved as ``policy.pt`` run folders and loaded through the real ``shaping.subpolicies`` path, against ours
without shaping) and prints ``shaping overhead: <percent>%``. ``--q-init`` does the same for the warm start
``shaping=q_init`` on those sub-policies (its critic adds their Q-nets to every Q evaluation) and prints ``q_init
overhead: <percent>%``. The last line is always the ours/SB3 ratio.

Before that, the update alone: our loop's per-update hot path (its ``LeanSampler``, :func:`blend_rl.neural.loop.update`
on the ``LeanSACLoss`` algorithm, the loss statistics) against :class:`MinimalSAC`, a hand-written SAC update on the
same networks (copies of our actor and Q-nets: the same weights, the same fused Adam, preallocated batch tensors
drawn by one ``index_select`` each from plain tensors holding the same transitions, one ``torch._foreach_lerp_``
for the targets). Chunks of ``--update-chunk`` updates alternate between the two, ``--update-chunks`` of each; the
medians' ratio is printed as ``ours/minimal update cost: <x>`` (CPU-seconds on the CPU, synchronised wall clock on a
GPU).

``--device cuda`` runs all of it (our loop, the minimal update, SB3) with the networks, losses and replay on the GPU
(envs on the CPU) and names the card; without a CUDA GPU it says so in one line and measures nothing.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import tempfile
import time
from pathlib import Path

import torch

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
torch.set_num_threads(1)

from hydra import compose, initialize_config_dir  # noqa: E402
from loop_timing import timed_train  # noqa: E402  (bench/loop_timing.py)

from blend_rl.schema import register_configs  # noqa: E402

register_configs()
WARMUP_UPDATES = 300  # updates before timing starts (allocations, first-touch of the buffer, Adam state)
DEVICE = "cpu"  # --device: networks, losses and replay of our loop, the minimal update and SB3 (envs: CPU)


def make_cfg(overrides: list[str]):
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
        return compose(config_name="config", overrides=list(overrides))


def base_overrides(frames_total: int, warmup: int) -> list[str]:
    return [
        "experiment=sac_gym",
        "env=halfcheetah",
        "threads=1",
        "seed=0",
        f"algo.frames={frames_total}",
        f"algo.init_random_frames={warmup}",
        "algo.eval_every=100000000",
        "algo.eval_episodes=1",
        "algo.log_every=1000",
        "checkpoint.every=0",
        "progress=false",
        "logger.backends=[]",
        f"device={DEVICE}",
    ]


def ours(frames: int, warmup: int, extra: list[str] | None = None) -> float:
    """Frames per second of our loop over ``frames`` frames after the warm-up (eval and final save not timed)."""
    from blend_rl.neural.checkpoint import load_policy
    from blend_rl.neural.envs import env_signature, make_env, make_shaping
    from blend_rl.neural.loop import TrainingState, make_collector, make_replay_buffer
    from blend_rl.neural.losses import make_algorithm
    from blend_rl.shaping.factory import make_q_prior

    torch.manual_seed(0)
    start = warmup + WARMUP_UPDATES
    cfg = make_cfg(base_overrides(start + frames, warmup) + list(extra or []))
    probe = make_env(cfg.env)
    sig = env_signature(probe)
    probe.close()
    q_prior = make_q_prior(cfg, env_signature=sig, load_policy=load_policy, device=cfg.device)
    algo = make_algorithm(cfg.algo, sig, cfg.device, q_prior=q_prior)
    env_transforms, rb_transform = make_shaping(cfg, env_signature=sig, device=cfg.device)
    state = TrainingState(algo=algo, replay_buffer=make_replay_buffer(cfg.algo, rb_transform, torch.device(cfg.device)))
    collector = make_collector(cfg, algo.policy, transforms=env_transforms, frames_done=0, seed=0)
    eval_env = make_env(cfg.env, seed=1)
    # timed from the first update of the first batch past the warm-up
    return timed_train(cfg, state, collector, eval_env, start_frame=start)


LOG_2, LOG_SQRT_2PI = math.log(2.0), math.log(math.sqrt(2 * math.pi))


class MinimalSAC:
    """A minimal hand-written SAC update (clipped double-Q, fixed alpha, TD(0) target masked by termination) on
    copies of ``algo``'s networks, over plain tensors holding the transitions of ``rb``: the reference cost of an
    update on these networks, without tensordicts or loss modules."""

    def __init__(self, algo, cfg, sig, rb, device: torch.device):
        import copy

        from blend_rl.neural.networks import make_qvalue

        a, loss = cfg.algo, algo.loss
        self.actor = copy.deepcopy(loss._actor_net[0]).to(device)  # obs -> (loc, scale)
        self.qs, stacked = [], dict(loss.qvalue_network_params.items(True, True))
        for k in range(loss.num_qvalue_nets):
            q = make_qvalue(sig, a.hidden, a.activation).to(device)
            q.load_state_dict({".".join(key): value.data[k].clone() for key, value in stacked.items()})
            self.qs.append(q.module)  # StateActionMLP(observation, action)
        self.targets = copy.deepcopy(self.qs)
        self.q_params = [p for q in self.qs for p in q.parameters()]
        self.t_params = [p for q in self.targets for p in q.parameters()]
        for p in self.t_params:
            p.requires_grad_(False)
        fused = device.type in ("cpu", "cuda")
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=a.actor_lr, fused=fused)
        self.critic_opt = torch.optim.Adam(self.q_params, lr=a.critic_lr, fused=fused)
        self.alpha, self.gamma, self.tau = float(a.alpha), float(a.gamma), float(a.tau)
        data = rb.storage[: len(rb)].to(device)
        self.data = [
            data.get(k).reshape(len(rb), -1).float()
            for k in ("observation", "action", ("next", "observation"), ("next", "reward"))
        ]
        self.data.append((~data.get(("next", "terminated"))).reshape(len(rb), -1).float())
        self.n, self.batch = len(rb), int(a.batch_size)
        self.buf = [torch.empty(self.batch, t.shape[1], device=device) for t in self.data]
        self.device = device

    def _pi(self, obs):
        loc, scale = self.actor(obs)
        eps = torch.randn_like(loc)
        u = loc + scale * eps
        log_prob = (-0.5 * eps * eps - scale.log() - LOG_SQRT_2PI).sum(-1)
        log_prob = log_prob - (2.0 * (LOG_2 - u - torch.nn.functional.softplus(-2.0 * u))).sum(-1)
        return torch.tanh(u), log_prob

    def step(self) -> None:
        idx = torch.randint(self.n, (self.batch,), device=self.device)
        for src, dst in zip(self.data, self.buf, strict=True):
            torch.index_select(src, 0, idx, out=dst)
        obs, act, next_obs, reward, not_term = self.buf
        with torch.no_grad():
            next_act, next_logp = self._pi(next_obs)
            next_q = torch.min(self.targets[0](next_obs, next_act), self.targets[1](next_obs, next_act))
            y = reward.squeeze(-1) + self.gamma * not_term.squeeze(-1) * (next_q.squeeze(-1) - self.alpha * next_logp)
        critic = sum(torch.nn.functional.mse_loss(q(obs, act).squeeze(-1), y) for q in self.qs)
        new_act, logp = self._pi(obs)
        for p in self.q_params:
            p.requires_grad_(False)
        min_q = torch.min(self.qs[0](obs, new_act), self.qs[1](obs, new_act)).squeeze(-1)
        for p in self.q_params:
            p.requires_grad_(True)
        actor = (self.alpha * logp - min_q).mean()
        self.actor_opt.zero_grad(set_to_none=True)
        self.critic_opt.zero_grad(set_to_none=True)
        (critic + actor).backward()
        self.actor_opt.step()
        self.critic_opt.step()
        torch._foreach_lerp_(self.t_params, [p.detach() for p in self.q_params], self.tau)


def update_cost(device: torch.device, chunks: int, chunk: int) -> float:
    """``ours/minimal`` cost of one SAC update on HalfCheetah's networks (2x256, batch 256), over a replay of
    ``2 * batch`` random-action frames; prints both per-update times and updates/s."""
    from blend_rl.neural.envs import env_signature, make_env
    from blend_rl.neural.loop import LeanSampler, LossStats, make_replay_buffer, update
    from blend_rl.neural.losses import make_algorithm

    torch.manual_seed(0)
    cfg = make_cfg(base_overrides(10_000, 1_000))
    env = make_env(cfg.env, seed=0)
    sig = env_signature(env)
    frames = env.rollout(2 * int(cfg.algo.batch_size), break_when_any_done=False)  # uniformly random actions
    env.close()
    algo = make_algorithm(cfg.algo, sig, device)
    rb = make_replay_buffer(cfg.algo, device=device)
    rb.extend(frames.reshape(-1))
    minimal, stats, grad_clip = MinimalSAC(algo, cfg, sig, rb, device), LossStats(), cfg.algo.grad_clip

    sample = LeanSampler(rb) if LeanSampler.applies(rb) else rb.sample  # as blend_rl.neural.loop.train picks

    def ours_step():  # what blend_rl.neural.loop.train's learn() does per update
        out = update(algo, sample().to(device), grad_clip=grad_clip, frames=0)
        stats.add(out)

    cuda = device.type == "cuda"

    def clock():
        if cuda:
            torch.cuda.synchronize(device)
            return time.perf_counter()
        return time.process_time()

    def timed(fn) -> float:
        t = clock()
        for _ in range(chunk):
            fn()
        return (clock() - t) / chunk

    for fn in (ours_step, minimal.step):  # allocations, Adam state, first touch
        timed(fn)
    times = {"ours": [], "minimal": []}
    for _ in range(chunks):  # A B A B ...: the machine's drift cancels in the medians
        times["ours"].append(timed(ours_step))
        times["minimal"].append(timed(minimal.step))
        stats.pop()
    unit = "ms (synchronised wall clock)" if cuda else "CPU-ms"
    for name, values in times.items():
        med = statistics.median(values)
        print(
            f"{name} update: median {1e3 * med:.3f} {unit} ({1 / med:.1f} updates/s) over {chunks} chunks of {chunk}",
            flush=True,
        )
    return statistics.median(times["ours"]) / statistics.median(times["minimal"])


def sb3(frames: int, warmup: int, device: str = "cpu") -> float:
    import gymnasium as gym
    from stable_baselines3 import SAC

    torch.manual_seed(0)
    env = gym.make("HalfCheetah-v5")
    model = SAC(
        "MlpPolicy",
        env,
        learning_rate=3e-4,
        buffer_size=1_000_000,
        learning_starts=warmup,
        batch_size=256,
        tau=0.005,
        gamma=0.99,
        train_freq=1,
        gradient_steps=1,
        ent_coef=0.2,
        policy_kwargs={"net_arch": [256, 256]},
        device=device,
        seed=0,
        verbose=0,
    )
    model.learn(warmup + WARMUP_UPDATES)
    t0, c0 = time.perf_counter(), time.process_time()
    model.learn(frames, reset_num_timesteps=False)
    return frames / (time.perf_counter() - t0), frames / (time.process_time() - c0)


def make_subpolicies(folder: Path, n: int = 2) -> list[str]:
    """``n`` run folders with the ``policy.pt`` of fresh 2x256 SAC networks (frozen sub-policies: only cost matters)."""
    from blend_rl.neural.checkpoint import save_policy
    from blend_rl.neural.envs import env_signature, make_env
    from blend_rl.neural.losses import make_algorithm

    runs = []
    for i, sub in enumerate(["forward", "ctrl"][:n]):
        torch.manual_seed(100 + i)
        cfg = make_cfg(base_overrides(1000, 100) + [f"env.subreward={sub}"])
        env = make_env(cfg.env)
        sig = env_signature(env)
        env.close()
        run_dir = folder / sub
        run_dir.mkdir(parents=True)
        save_policy(run_dir, make_algorithm(cfg.algo, sig), cfg, sig, 0)
        runs.append(str(run_dir))
    return runs


def alternate(sides: dict, repeats: int) -> dict[str, list[float]]:
    """Wall-clock frames/s of each side, A B A B ...; also prints frames per CPU-second (less sensitive to other
    jobs on a shared machine: both sides run in one process on one thread)."""
    results = {name: [] for name in sides}
    cpu = {name: [] for name in sides}
    for r in range(repeats):
        for name in sides:  # A B A B ...: drift of the machine's load cancels in the medians
            fps, fpc = sides[name]()
            results[name].append(fps)
            cpu[name].append(fpc)
            print(f"  run {r + 1}/{repeats} {name}: {fps:.1f} frames/s ({fpc:.1f} frames per CPU-s)", flush=True)
    for name, values in results.items():
        print(
            f"{name}: median {statistics.median(values):.1f} frames/s, {statistics.median(cpu[name]):.1f} frames "
            f"per CPU-s over {len(values)} runs",
            flush=True,
        )
    return results


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--frames", type=int, default=20_000, help="timed frames per run (after the warm-up)")
    p.add_argument("--warmup", type=int, default=1_000, help="uniformly random frames before the first update")
    p.add_argument("--repeats", type=int, default=2, help="runs per side, alternated")
    p.add_argument("--quick", action="store_true", help="2000 timed frames per run (a smoke test)")
    p.add_argument("--shaping", action="store_true", help="also measure the ValueShaping overhead of our loop")
    p.add_argument(
        "--n-samples",
        type=int,
        nargs="+",
        default=[4],
        help="shaping.n_samples values to measure (the first is the headline)",
    )
    p.add_argument("--q-init", action="store_true", help="also measure the warm start shaping=q_init's overhead")
    p.add_argument("--no-sb3", action="store_true", help="skip the SB3 comparison (shaping only; no ratio line)")
    p.add_argument(
        "--device",
        default="cpu",
        choices=["cpu", "cuda"],
        help="where the networks, losses and replay live (ours, minimal and SB3); envs step on the CPU",
    )
    p.add_argument(
        "--update-chunks",
        type=int,
        default=None,
        help="alternated chunks per side of the update timing (default 20; 4 with --quick)",
    )
    p.add_argument("--update-chunk", type=int, default=50, help="updates per chunk of the update timing")
    args = p.parse_args()
    global DEVICE
    if args.device == "cuda":
        if not torch.cuda.is_available():
            sys.exit(
                f"--device cuda: not measured: torch {torch.__version__} sees no CUDA GPU on this machine; run it "
                f"on a machine with one (or use --device cpu)"
            )
        card = torch.cuda.get_device_name(0)
    else:
        card = "CPU"
    DEVICE = args.device
    frames = 2_000 if args.quick else args.frames
    print(
        f"SAC HalfCheetah-v5 on {args.device} ({card}), {frames} timed frames after {args.warmup} random + "
        f"{WARMUP_UPDATES} warm-up frames, torch threads {torch.get_num_threads()}",
        flush=True,
    )
    chunks = args.update_chunks or (4 if args.quick else 20)
    ratio = update_cost(torch.device(args.device), chunks, args.update_chunk)
    print(f"ours/minimal update cost: {ratio:.3f}", flush=True)

    if args.q_init:
        with tempfile.TemporaryDirectory() as tmp:
            warm = ["shaping=q_init", f"shaping.subpolicies=[{','.join(make_subpolicies(Path(tmp)))}]"]
            print("shaping=q_init, 2 SAC sub-policies:", flush=True)
            res = alternate(
                {"ours": lambda: ours(frames, args.warmup), "ours+q_init": lambda: ours(frames, args.warmup, warm)},
                args.repeats,
            )
            slower = statistics.median(res["ours"]) / statistics.median(res["ours+q_init"]) - 1.0
            print(f"q_init overhead: {100 * slower:.1f}%", flush=True)
    if args.shaping:
        with tempfile.TemporaryDirectory() as tmp:
            subs = make_subpolicies(Path(tmp))
            overhead = {}
            for k in args.n_samples:
                shaped = ["shaping=value", f"shaping.subpolicies=[{','.join(subs)}]", f"shaping.n_samples={k}"]
                print(f"shaping=value, 2 SAC sub-policies, shaping.n_samples={k}:", flush=True)
                res = alternate(
                    {
                        "ours": lambda: ours(frames, args.warmup),
                        "ours+shaping": lambda sh=shaped: ours(frames, args.warmup, sh),
                    },
                    args.repeats,
                )
                overhead[k] = statistics.median(res["ours"]) / statistics.median(res["ours+shaping"]) - 1.0
                print(f"shaping overhead (n_samples={k}): {100 * overhead[k]:.1f}%", flush=True)
        # the first --n-samples value (default 4, conf/shaping/value.yaml's) is the headline number
        print(f"shaping overhead: {100 * overhead[args.n_samples[0]]:.1f}%", flush=True)
    if args.no_sb3:
        return
    res = alternate(
        {"ours": lambda: ours(frames, args.warmup), "sb3": lambda: sb3(frames, args.warmup, DEVICE)}, args.repeats
    )
    print(f"ours/sb3 frames/s ratio: {statistics.median(res['ours']) / statistics.median(res['sb3']):.2f}")


if __name__ == "__main__":
    main()
