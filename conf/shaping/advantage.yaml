# Reward replaced by sum_i (Q_i(s,a) - V_i(s)): Eq. 4.4 through the sub-policies' critics (neural SAC only;
# for tabular soft-Q it is log_policy exactly). blend_rl/shaping/transform.py.
defaults:
  - /schema/shaping@_here_: shaping
  - _self_

modes: [advantage]           # composition mode(s) to run; see blend_rl/shaping/potentials.py
subpolicies: null            # tabular: run folder with subpolicies.pt (null = train here); neural: list of run folders;
                             # neural blend experiments: another run of the experiment whose sub-policies to reuse
zero_reward: null            # neural value_corrected: run folder of a policy trained on the zero reward (same env)
where: env                   # neural: shape in the env (collector side) or on replay samples (replay)
n_samples: 4                 # neural SAC: action samples per state in V(s) = E[Q - alpha log pi] (16: +32 % time)
