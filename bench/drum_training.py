"""What a ``python train.py experiment=drum_sac`` run costs on this machine, phase by phase, at each thread count.

    python bench/drum_training.py [--threads 1 2] [--repeats 2] [--updates 300] [--frames 1000] [--demos 16]
                                  [--device cpu|cuda]

The four phases of the real run, each timed through the code the run itself uses, with the run's own config
(``conf/experiment/drum_sac.yaml``):

1. start-up: replaying the planner demonstrations through the training env
   (:func:`blend_rl.neural.demo_replay.demo_buffer`, ``--demos`` of them, scaled to the file's count);
2. pre-training: :func:`blend_rl.neural.loop.pretrain` updates (critic loss + behaviour cloning, batch 256);
3. online: frames of :func:`blend_rl.neural.loop.train` (collector, mixed demonstration batches, one update per
   frame), timed from the first update to the last as in ``bench/sac_throughput.py``;
4. one evaluation: the return episode and the validation scores with their video
   (:class:`blend_rl.drum.policy.DrumEvaluator`), of which a run does ``frames / eval_every + 1``.

The thread counts (``torch.set_num_threads``) alternate in one process (1 2 1 2 ...; drift of a shared machine
cancels in the medians). Each side's projection is start-up + ``pretrain_updates`` / updates-per-second +
``frames`` / frames-per-second + evaluations: the wall clock a whole run would take here. The last line is the
ratio of the projected times of the last and the first thread count. Run it on an otherwise idle machine: a second
busy process on a 2-core box makes 2 threads collapse (OpenMP spin-waits).

``--device cuda``: networks, losses and replay on the GPU (envs on the CPU), the card named in the first line;
without a CUDA GPU it says so in one line and measures nothing.
"""

from __future__ import annotations

import argparse
import logging
import statistics
import sys
import time
from pathlib import Path

import torch
import torchrl  # noqa: F401  (imported before its logger is quietened below: importing it sets the level)

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from hydra import compose, initialize_config_dir  # noqa: E402
from loop_timing import timed_train  # noqa: E402  (bench/loop_timing.py)

from blend_rl.schema import register_configs  # noqa: E402

register_configs()
DEVICE = "cpu"  # --device
logging.getLogger("torchrl").setLevel(logging.WARNING)  # its INFO lines (storage allocation) clutter the table


def make_cfg(overrides: list[str]):
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
        return compose(
            config_name="config", overrides=["experiment=drum_sac", "progress=false", f"device={DEVICE}", *overrides]
        )


class Phases:
    """The run's algorithm, demonstration buffer and envs, built once; each method times one phase."""

    def __init__(self, n_demos: int):
        from blend_rl.drum.config import drumkit_options
        from blend_rl.drum.planner_demonstrations import load_demos
        from blend_rl.neural.demo_replay import demo_buffer
        from blend_rl.neural.envs import env_signature, make_env
        from blend_rl.neural.losses import make_algorithm

        torch.manual_seed(0)
        self.full = make_cfg([])
        self.cfg = make_cfg([f"algo.demo_limit={n_demos}"])
        self.n_file = len(load_demos(self.cfg.algo.demos, drumkit_options(self.cfg.env))["scores"])
        probe = make_env(self.cfg.env)
        self.sig = env_signature(probe)
        probe.close()
        self.algo = make_algorithm(self.cfg.algo, self.sig, self.cfg.device)
        t0 = time.perf_counter()
        self.demo_rb = demo_buffer(self.cfg)
        n = min(n_demos, self.n_file)
        self.startup_s = (time.perf_counter() - t0) * self.n_file / n
        print(
            f"start-up: {n} of {self.n_file} demonstrations replayed in {time.perf_counter() - t0:.1f} s "
            f"(~{self.startup_s:.0f} s for all)",
            flush=True,
        )

    def state(self, frames: int = 0):
        from blend_rl.neural.loop import TrainingState, make_replay_buffer

        cfg = make_cfg([f"algo.frames={frames or 1000}"])
        rb = make_replay_buffer(cfg.algo, device=torch.device(cfg.device))
        return TrainingState(algo=self.algo, replay_buffer=rb)

    def pretrain(self, updates: int) -> float:
        """Pre-training updates per second (after 20 untimed ones)."""
        from blend_rl.neural.loop import pretrain

        a = self.cfg.algo
        state = self.state()
        pretrain(state, self.demo_rb, 20, batch_size=int(a.batch_size), device=self.cfg.device, grad_clip=a.grad_clip)
        t0 = time.perf_counter()
        pretrain(
            state,
            self.demo_rb,
            20 + updates,
            batch_size=int(a.batch_size),
            device=self.cfg.device,
            grad_clip=a.grad_clip,
        )
        return updates / (time.perf_counter() - t0)

    def online(self, frames: int) -> float:
        """Online frames per second of the real loop, first update to last (no evaluation inside)."""
        from blend_rl.neural.envs import make_env
        from blend_rl.neural.loop import make_collector

        batch, fpb = int(self.cfg.algo.batch_size), int(self.cfg.collector.frames_per_batch)
        # the first updates wait for a batch of online frames; the timed stretch starts at the first update
        total = batch + fpb + max(frames, fpb)
        cfg = make_cfg([f"algo.frames={total}", f"algo.eval_every={10 * total}", "algo.eval_episodes=1"])
        state = self.state(total)
        state.demo_rb, state.last_eval = self.demo_rb, 0  # mixed batches as in the run; no evaluation at frame 0
        collector = make_collector(cfg, self.algo.policy, transforms=None, frames_done=0, seed=0)
        eval_env = make_env(cfg.env, seed=1)
        return timed_train(cfg, state, collector, eval_env)[0]

    def evaluation(self) -> float:
        """Seconds of one evaluation as the run does it: the return episode, then the validation scores + video."""
        from blend_rl.experiments.neural import make_evaluator
        from blend_rl.neural.envs import make_env
        from blend_rl.neural.loop import evaluate

        eval_env, evaluator = make_env(self.full.env, seed=1), make_evaluator(self.full)
        try:
            t0 = time.perf_counter()
            evaluate(self.algo.policy, eval_env, int(self.full.algo.eval_episodes))
            evaluator(self.algo.policy)
            return time.perf_counter() - t0
        finally:
            eval_env.close()
            evaluator.close()


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--threads", type=int, nargs="+", default=[1, 2], help="torch thread counts to compare")
    p.add_argument("--repeats", type=int, default=2, help="measurements per thread count, alternated")
    p.add_argument("--updates", type=int, default=300, help="timed pre-training updates per measurement")
    p.add_argument("--frames", type=int, default=1000, help="timed online frames per measurement")
    p.add_argument("--demos", type=int, default=16, help="demonstrations replayed for the start-up estimate")
    p.add_argument(
        "--device",
        default="cpu",
        choices=["cpu", "cuda"],
        help="where networks, losses and replay live (envs step on the CPU)",
    )
    p.add_argument("--no-eval", action="store_true", help="skip timing the evaluation (the projection then omits it)")
    args = p.parse_args()
    if any(t < 1 for t in args.threads):
        p.error("--threads must be >= 1")
    global DEVICE
    if args.device == "cuda" and not torch.cuda.is_available():
        sys.exit(
            f"--device cuda: not measured: torch {torch.__version__} sees no CUDA GPU on this machine; run it "
            f"on a machine with one (or use --device cpu)"
        )
    DEVICE = args.device
    print(f"device: {args.device} ({torch.cuda.get_device_name(0) if args.device == 'cuda' else 'CPU'})", flush=True)
    torch.set_num_threads(args.threads[0])
    ph = Phases(args.demos)
    a = ph.full.algo
    n_evals = int(a.frames) // int(a.eval_every) + 1
    print(
        f"experiment=drum_sac: {int(a.pretrain_updates)} pre-training updates, {int(a.frames)} frames, {n_evals} "
        f"evaluations; {args.updates} updates and {args.frames} frames per measurement",
        flush=True,
    )
    rates: dict[int, dict[str, list[float]]] = {t: {"pretrain": [], "online": [], "eval": []} for t in args.threads}
    for r in range(args.repeats):
        for t in args.threads:
            torch.set_num_threads(t)
            ups, fps = ph.pretrain(args.updates), ph.online(args.frames)
            ev = ph.evaluation() if not args.no_eval and r == 0 else None
            rates[t]["pretrain"].append(ups)
            rates[t]["online"].append(fps)
            if ev is not None:
                rates[t]["eval"].append(ev)
            print(
                f"  run {r + 1}/{args.repeats}, {t} thread(s): pre-training {ups:.1f} updates/s, online {fps:.1f} "
                f"frames/s" + (f", one evaluation {ev:.1f} s" if ev is not None else ""),
                flush=True,
            )
    projected = {}
    for t in args.threads:
        ups, fps = statistics.median(rates[t]["pretrain"]), statistics.median(rates[t]["online"])
        ev = statistics.median(rates[t]["eval"]) if rates[t]["eval"] else 0.0
        parts = {
            "start-up": ph.startup_s,
            "pre-training": int(a.pretrain_updates) / ups,
            "online": int(a.frames) / fps,
            "evaluations": n_evals * ev,
        }
        projected[t] = sum(parts.values())
        print(
            f"{t} thread(s): pre-training {ups:.1f} updates/s, online {fps:.1f} frames/s; projected run "
            f"{projected[t] / 60:.1f} min (" + ", ".join(f"{k} {v / 60:.1f}" for k, v in parts.items()) + ")",
            flush=True,
        )
    first, last = args.threads[0], args.threads[-1]
    print(f"projected run time, {last} / {first} thread(s): {projected[last] / projected[first]:.2f}")


if __name__ == "__main__":
    main()
