# shared settings of every command (sourced by worker.sh and gather.sh; run them from anywhere, they cd to the repository root)
# The composite learners learn without demonstrations (no pre-training, no behaviour cloning, no demonstration
# rows in the batches): SAC from scratch apart from the sub-policies that shape it. Otherwise the reduced budget of
# docs/results/drum/blend_subskill (20 k frames per learner, evaluations every 2 k frames on the 8 validation scores).
S="experiment=drum_blend algo.frames=20000 algo.demos=null algo.pretrain_updates=0 algo.eval_every=2000 algo.eval_episodes=8 progress=false threads=1 env.eval_video_s=0"
O=outputs/drum_blend_nodemo
# beside $O, not in it (the report reads every metrics.json under $O): the per-pad subskills of
# docs/results/drum/blend_subskill (trained there, with their demonstrations; copied: README.md) and the oracle runs
SUBS=outputs/drum_blend_nodemo_subs
ORACLE=outputs/drum_blend_nodemo_oracle
