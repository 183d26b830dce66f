# One worker of two: takes (seed, mode) tasks in order, each at most once (../task_loop.sh). Task 0:value_corrected
# trains the sub-policies (snare, tom, zero) in seed 0's folder; every other shaped task reuses them.
cd "$(dirname "$0")/../../../.." && . docs/results/drum/blend/S.sh
TASKS="0:value_corrected 1:none 2:none 0:none 0:value 0:log_policy 0:q_sum"
for s in 1 2 3 4; do
  [ $s -ge 3 ] && TASKS="$TASKS $s:none"
  for m in value value_corrected log_policy q_sum; do [ "$s:$m" != 0:value_corrected ] && TASKS="$TASKS $s:$m"; done
done
# shaped tasks wait for the sub-policies (zero is the last one task 0:value_corrected trains)
ready() { [ "${1##*:}" = none ] || [ "$1" = 0:value_corrected ] || done_run $O/seed0/subpolicies/zero; }
run_task() {  # seed, mode
  if [ "$1:$2" = 0:value_corrected ]; then src=""; else src="shaping.subpolicies=$O/seed0"; fi
  python train.py $S seed=$1 "shaping.modes=[$2]" $src hydra.run.dir=$O/seed$1 > $O/seed$1.$2.log 2>&1
}
. docs/results/drum/task_loop.sh
