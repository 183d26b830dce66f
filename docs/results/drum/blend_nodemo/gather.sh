# After the workers: one invocation per seed with every mode that seed finished (all reused, nothing trains)
# writes the seed's metrics.json and curves.csv over those modes (the report pairs the modes by seed).
cd "$(dirname "$0")/../../../.." && . docs/results/drum/blend_nodemo/S.sh
. docs/results/drum/done_run.sh
for s in 0 1 2 3 4; do
  modes=""
  for m in none value value_corrected; do done_run $O/seed$s/modes/$m && modes="$modes,$m"; done
  [ -z "$modes" ] && { echo "seed $s: no finished mode"; continue; }
  python train.py $S seed=$s "shaping.modes=[${modes#,}]" shaping.subpolicies=$SUBS hydra.run.dir=$O/seed$s \
    > $O/seed$s.gather.log 2>&1
  echo "seed $s [${modes#,}] rc=$?"
done
