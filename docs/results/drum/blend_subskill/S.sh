# shared settings of every command (sourced by worker.sh and gather.sh; run them from anywhere, they cd to the repository root)
# The reduced budget of docs/results/drum/blend (a fifth of drum_sac's per learner), with per-pad subskill
# demonstrations for the snare and tom sub-policies.
S="experiment=drum_blend algo.frames=20000 algo.subpolicy_frames=15000 algo.pretrain_updates=10000 algo.eval_every=2000 algo.eval_episodes=8 progress=false threads=1 env.eval_video_s=0 algo.subpolicy_demos=data/drum/subskill"
O=outputs/drum_blend5_sub
ALL="shaping.modes=[none,value,value_corrected,log_policy,q_sum]"
