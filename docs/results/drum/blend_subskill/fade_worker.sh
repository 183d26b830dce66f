# One worker of two for the faded warm start (q_init with shaping.prior_fade): the <seed>:q_init tasks only, into
# outputs/drum_blend5_fade, which holds copies of this round's seed-0 sub-policies and `none` learners (with their
# lock folders), so that each seed is paired with the same `none` learner as the other modes (README.md).
cd "$(dirname "$0")/../../../.." && . docs/results/drum/blend_subskill/S.sh
O=outputs/drum_blend5_fade
FADE="shaping.prior_fade=[4000,12000]"
TASKS="0:q_init 1:q_init 2:q_init 3:q_init 4:q_init"
ready() { true; }
run_task() {
  python train.py $S seed=$1 "shaping.modes=[q_init]" "$FADE" shaping.subpolicies=$O/seed0 hydra.run.dir=$O/seed$1 \
    > $O/seed$1.q_init.log 2>&1
}
. docs/results/drum/task_loop.sh
