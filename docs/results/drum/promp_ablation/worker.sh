# One worker (start one or two): the blend_subskill round's `none` learner with the ProMP term switched off
# (env.reward_weights.promp=0: the learner gets the hit, wrong and vaj terms only), seeds 0-4, each in
# $O/seed<s>/modes/none. Paired with that round's `none` learners (the same seeds, settings and demonstrations,
# which are replayed through this env, so their rewards lose the ProMP term too). ../task_loop.sh takes the tasks.
cd "$(dirname "$0")/../../../.." && . docs/results/drum/blend_subskill/S.sh
O=outputs/drum_blend5_nopromp
TASKS="0:nopromp 1:nopromp 2:nopromp 3:nopromp 4:nopromp"
ready() { true; }
run_task() {  # seed, "nopromp"
  python train.py $S seed=$1 "shaping.modes=[none]" env.reward_weights.promp=0 hydra.run.dir=$O/seed$1 \
    > $O/seed$1.$2.log 2>&1
}
mkdir -p $O
. docs/results/drum/task_loop.sh
