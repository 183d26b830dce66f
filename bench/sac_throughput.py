"""Throughput of our SAC loop against Stable-Baselines3's SAC, same hyperparameters, HalfCheetah-v5, one core.

    python bench/sac_throughput.py [--frames 20000] [--repeats 2] [--quick] [--shaping] [--n-samples 4] [--q-init]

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
"""

from __future__ import annotations

import argparse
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


def make_cfg(overrides: list[str]):
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
        return compose(config_name="config", overrides=list(overrides))


def base_overrides(frames_total: int, warmup: int) -> list[str]:
    return ["experiment=sac_gym", "env=halfcheetah", "threads=1", "seed=0", f"algo.frames={frames_total}",
            f"algo.init_random_frames={warmup}", "algo.eval_every=100000000", "algo.eval_episodes=1",
            "algo.log_every=1000", "checkpoint.every=0", "progress=false", "logger.backends=[]"]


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
    state = TrainingState(algo=algo, replay_buffer=make_replay_buffer(cfg.algo, rb_transform))
    collector = make_collector(cfg, algo.policy, transforms=env_transforms, frames_done=0, seed=0)
    eval_env = make_env(cfg.env, seed=1)
    # timed from the first update of the first batch past the warm-up
    return timed_train(cfg, state, collector, eval_env, start_frame=start)


def sb3(frames: int, warmup: int) -> float:
    import gymnasium as gym
    from stable_baselines3 import SAC

    torch.manual_seed(0)
    env = gym.make("HalfCheetah-v5")
    model = SAC("MlpPolicy", env, learning_rate=3e-4, buffer_size=1_000_000, learning_starts=warmup, batch_size=256,
                tau=0.005, gamma=0.99, train_freq=1, gradient_steps=1, ent_coef=0.2,
                policy_kwargs={"net_arch": [256, 256]}, device="cpu", seed=0, verbose=0)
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
        print(f"{name}: median {statistics.median(values):.1f} frames/s, {statistics.median(cpu[name]):.1f} frames "
              f"per CPU-s over {len(values)} runs", flush=True)
    return results


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--frames", type=int, default=20_000, help="timed frames per run (after the warm-up)")
    p.add_argument("--warmup", type=int, default=1_000, help="uniformly random frames before the first update")
    p.add_argument("--repeats", type=int, default=2, help="runs per side, alternated")
    p.add_argument("--quick", action="store_true", help="2000 timed frames per run (a smoke test)")
    p.add_argument("--shaping", action="store_true", help="also measure the ValueShaping overhead of our loop")
    p.add_argument("--n-samples", type=int, nargs="+", default=[4],
                   help="shaping.n_samples values to measure (the first is the headline)")
    p.add_argument("--q-init", action="store_true", help="also measure the warm start shaping=q_init's overhead")
    p.add_argument("--no-sb3", action="store_true", help="skip the SB3 comparison (shaping only; no ratio line)")
    args = p.parse_args()
    frames = 2_000 if args.quick else args.frames
    print(f"SAC HalfCheetah-v5, {frames} timed frames after {args.warmup} random + {WARMUP_UPDATES} warm-up frames, "
          f"torch threads {torch.get_num_threads()}", flush=True)

    if args.q_init:
        with tempfile.TemporaryDirectory() as tmp:
            warm = ["shaping=q_init", f"shaping.subpolicies=[{','.join(make_subpolicies(Path(tmp)))}]"]
            print("shaping=q_init, 2 SAC sub-policies:", flush=True)
            res = alternate({"ours": lambda: ours(frames, args.warmup),
                             "ours+q_init": lambda: ours(frames, args.warmup, warm)}, args.repeats)
            slower = statistics.median(res["ours"]) / statistics.median(res["ours+q_init"]) - 1.0
            print(f"q_init overhead: {100 * slower:.1f}%", flush=True)
    if args.shaping:
        with tempfile.TemporaryDirectory() as tmp:
            subs = make_subpolicies(Path(tmp))
            overhead = {}
            for k in args.n_samples:
                shaped = ["shaping=value", f"shaping.subpolicies=[{','.join(subs)}]", f"shaping.n_samples={k}"]
                print(f"shaping=value, 2 SAC sub-policies, shaping.n_samples={k}:", flush=True)
                res = alternate({"ours": lambda: ours(frames, args.warmup),
                                 "ours+shaping": lambda sh=shaped: ours(frames, args.warmup, sh)}, args.repeats)
                overhead[k] = statistics.median(res["ours"]) / statistics.median(res["ours+shaping"]) - 1.0
                print(f"shaping overhead (n_samples={k}): {100 * overhead[k]:.1f}%", flush=True)
        # the first --n-samples value (default 4, conf/shaping/value.yaml's) is the headline number
        print(f"shaping overhead: {100 * overhead[args.n_samples[0]]:.1f}%", flush=True)
    if args.no_sb3:
        return
    res = alternate({"ours": lambda: ours(frames, args.warmup), "sb3": lambda: sb3(frames, args.warmup)},
                    args.repeats)
    print(f"ours/sb3 frames/s ratio: {statistics.median(res['ours']) / statistics.median(res['sb3']):.2f}")


if __name__ == "__main__":
    main()
