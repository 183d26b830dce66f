# After the fade workers: every seed's metrics.json over `none` and the faded `q_init` (../../gather_seeds.sh).
cd "$(dirname "$0")/../../../.." && . docs/results/drum/blend_subskill/S.sh
O=outputs/drum_blend5_fade S="$S shaping.prior_fade=[4000,12000]"
SUBS=$O/seed0 MODES="none q_init"
. docs/results/drum/gather_seeds.sh
