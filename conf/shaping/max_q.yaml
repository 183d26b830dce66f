# Baseline: zero-shot, act on max_i Q_i, each sub-policy's value on its OWN sub-reward (not GPI: the values are on
# different rewards; the rule blend_rl called gpi before).
defaults:
  - /schema/shaping@_here_: shaping
  - _self_

modes: [max_q]               # composition mode(s) to run; see blend_rl/shaping/potentials.py
subpolicies: null            # tabular: run folder with subpolicies.pt (null = train here); neural: list of run folders;
                             # neural blend experiments: another run of the experiment whose sub-policies to reuse
zero_reward: null            # neural value_corrected: run folder of a policy trained on the zero reward (same env)
where: env                   # neural: shape in the env (collector side) or on replay samples (replay)
n_samples: 4                 # neural SAC: action samples per state in V(s) = E[Q - alpha log pi] (16: +32 % time)
