# After both workers: one invocation per seed with every mode (all finished: reused) writes the seed's metrics.json.
cd "$(dirname "$0")/../../../.." && . docs/results/drum/blend_subskill/S.sh
for s in 0 1 2 3 4; do python train.py $S seed=$s "$ALL" shaping.subpolicies=$O/seed0 hydra.run.dir=$O/seed$s > $O/seed$s.gather.log 2>&1; echo "seed $s rc=$?"; done
