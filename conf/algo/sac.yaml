# Soft actor-critic (TorchRL SACLoss, v2: twin Q-nets, no V-net) on a continuous-action env.
defaults:
  - /schema/algo@_here_: sac
  - _self_

name: sac                    # algorithm label in metrics.json (and the loss module the loop builds)
alpha: 0.2                   # entropy temperature: fixed value, or the initial one when learn_alpha is true
learn_alpha: false           # false = fixed temperature (keeps sub-policy soft values MaxEnt-consistent)
target_entropy: null         # entropy target of the learned temperature; null = -(action dimensions)
min_alpha: null              # floor of the learned temperature (null = none)
gamma: 0.99                  # discount factor
frames: 100000               # env frames (steps) of the whole run: the x-axis of every curve
subpolicy_frames: null       # blend experiments: frames of each sub-policy (null = frames; reported, never counted)
subpolicy_demos: null        # blend experiments: each env.subrewards sub-policy imitates <this>_<name>.npz instead of
                             # demos (data/drum/planner_demos: planner_demos_snare.npz ...); null = demos for all
init_random_frames: 5000     # first frames drawn uniformly from the action space (no updates before them)
batch_size: 256              # transitions per gradient update
buffer_size: 1000000         # replay capacity in transitions (allocated up to min(buffer_size, frames))
utd_ratio: 1.0               # update-to-data ratio: gradient updates per collected frame
tau: 0.005                   # target-network Polyak rate: target <- (1 - tau) target + tau online
hidden: [256, 256]           # hidden layer widths of the actor and of each Q-net
activation: relu             # hidden activation: relu | tanh | elu
num_qvalue_nets: 2           # Q-nets whose minimum is the critic (clipped double-Q)
critic_layer_norm: false     # LayerNorm after each hidden layer of the Q-nets (curbs over-estimation off the data,
                             # e.g. after pre-training on demonstrations; RLPD, Ball et al. 2023)
loss_function: l2            # critic regression loss: l2 | l1 | smooth_l1
actor_lr: 3.0e-4             # Adam learning rate of the actor
critic_lr: 3.0e-4            # Adam learning rate of the Q-nets
alpha_lr: 3.0e-4             # Adam learning rate of log(alpha) (when learn_alpha)
grad_clip: null              # clip each optimiser's gradient norm to this value (null = no clipping)
compile: false               # torch.compile the loss (forward and backward) of every update; off by default (not
                             # measured on a GPU here; on the CPU it only adds compile time)
compile_mode: null           # torch.compile mode (null = torch's default; reduce-overhead, max-autotune, ...)
cudagraphs: false            # capture the whole update (loss, backward, Adam, target update) as a CUDA graph
                             # (tensordict's CudaGraphModule); needs device=cuda; the finite-loss check then runs
                             # after the update is applied; off by default (not measured on a GPU here)
prioritized: false           # prioritized replay: unavailable here (TorchRL's C++ extension does not load)
eval_every: 10000            # frames between deterministic evaluations on the separate eval env
eval_episodes: 5             # episodes per evaluation (mean return is logged)
log_every: 1000              # frames between train/ and time/ scalars (losses averaged over the interval)
demos: null                  # demonstration file replayed into a second buffer (drum kit: python -m blend_rl.drum.planner_demonstrations)
demo_limit: null             # use only the first N demonstrations of the file (quick runs, tests); null = all
demo_ratio: 0.25             # share of every batch drawn from the demonstrations (when demos is set)
pretrain_updates: 0          # updates on demonstrations before the first frame: critic loss + behaviour cloning (SAC)
pretrain_log_every: 1000     # pre-training updates between pretrain/ scalars (TensorBoard x-axis: updates)
bc_weight: 0.0               # online: + bc_weight * behaviour-cloning loss on the demonstration rows of every batch
