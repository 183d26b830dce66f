# The task loop of the blend comparisons' workers (blend/worker.sh, blend_subskill/worker.sh). Source it after
# setting O (the output folder) and TASKS ("<a>:<b> ...", taken in order) and defining `ready <task>` (fails while
# the task must wait, e.g. for the sub-policies) and `run_task <a> <b>`. Each task runs at most once over all
# workers: mkdir of $O/locks/<task> is the lock. Returns when every task has been taken.
# done_run <run folder> (for `ready`): done_run.sh.
. docs/results/drum/done_run.sh
mkdir -p $O/locks
while :; do
  picked=""
  for t in $TASKS; do
    [ -d $O/locks/$t ] && continue
    ready $t || continue
    mkdir $O/locks/$t 2>/dev/null || continue
    picked=$t; break
  done
  if [ -z "$picked" ]; then
    left=$(for t in $TASKS; do [ -d $O/locks/$t ] || echo $t; done)
    [ -z "$left" ] && break
    sleep 30; continue
  fi
  echo "$(date +%T) start $picked"
  run_task ${picked%%:*} ${picked##*:}; rc=$?
  echo "$(date +%T) done $picked rc=$rc"
done
echo "$(date +%T) no tasks left"
