# Baseline: zero-shot policy from sum_i Q_i (Haarnoja et al. 2018), no further learning.
defaults:
  - /schema/shaping@_here_: shaping
  - _self_

modes: [q_sum]               # composition mode(s) to run; see blend_rl/shaping/potentials.py
subpolicies: null            # tabular: run folder with subpolicies.pt (null = train here); neural: list of run folders;
                             # neural blend experiments: another run of the experiment whose sub-policies to reuse
zero_reward: null            # neural value_corrected: run folder of a policy trained on the zero reward (same env)
where: env                   # neural: shape in the env (collector side) or on replay samples (replay)
n_samples: 4                 # neural SAC: action samples per state in V(s) = E[Q - alpha log pi] (16: +32 % time)
entropy_correction: false    # q_sum: act on sum_i Q_i - (n-1) Q_0 (each Q_i counts the entropy bonus; true = once);
                             # neural runs take Q_0 from shaping.zero_reward
