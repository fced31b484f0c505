#!/usr/bin/env bash
# The recipe search of issue "show the learning": TD3 variants, 1,500 episodes each, trained in the fast physics,
# evaluated greedily in the exact physics (kuka_rl evaluate always runs exact) on the training and held-out objects.
#   bash bench/recipe_search.sh [VARIANT ...] [--seed S] [--eval-episodes N]   (default: every variant, seed 0, 100)
# Writes runs/recipe/<variant>/seed<S>/ (progress.csv, checkpoint/, eval_default.json, eval_test.json).
# Shared by every variant: config/td3.yaml + the object-yaw feature + sim_node.physics fast, batch 256.
set -euo pipefail
cd "$(dirname "$0")/.."
KUKA=.venv/bin/kuka_rl
OUT=runs/recipe
SEED=0
EVAL=100
VARIANTS=()
while [ $# -gt 0 ]; do
  case "$1" in
    --seed) SEED=$2; shift 2 ;;
    --eval-episodes) EVAL=$2; shift 2 ;;
    *) VARIANTS+=("$1"); shift ;;
  esac
done
mkdir -p "$OUT"
BASE="$OUT/td3_yaw_fast.yaml"
BURN_IN="$OUT/scripted_yaw_5k.safetensors"
.venv/bin/python -c "
from kuka_rl.config import load_config
load_config('config/td3.yaml', {'sim_node.include_object_yaw': True, 'sim_node.physics': 'fast',
    'learner_node.tensorboard': False, 'learner_node.checkpoint_every': 500,
    'learner_node.batch_size': 256, 'learner_node.snapshot_every': 100}).save('$BASE')"
[ -f "$BURN_IN" ] || $KUKA burn-in --scripted --config "$BASE" --transitions 5000 --out "$BURN_IN"
WITH_BURN_IN=(--set "learner_node.burn_in_file=\"$BURN_IN\"" --set learner_node.burn_in_transitions=5000
              --set learner_node.warmup_steps=0)
declare -A SETS=(
  [r1_burnin_utd2]="--set learner_node.updates_per_step=2.0"
  [r2_noburn_utd2]="--set learner_node.updates_per_step=2.0"
  [r3_mc_burnin_utd2]="--set learner_node.updates_per_step=2.0 --set learner_node.n_step=8"
  [r4_mc_noburn_utd2]="--set learner_node.updates_per_step=2.0 --set learner_node.n_step=8"
  [r5_n3_burnin_utd2]="--set learner_node.updates_per_step=2.0 --set learner_node.n_step=3"
  [r6_burnin_utd4_ln]="--set learner_node.updates_per_step=4.0 --set learner_node.agent_params.critic_layer_norm=true"
  [r7_n3_burnin_utd4_ln]="--set learner_node.updates_per_step=4.0 --set learner_node.agent_params.critic_layer_norm=true --set learner_node.n_step=3"
  [r8_n3_burnin_utd4_ln_s03]="--set learner_node.updates_per_step=4.0 --set learner_node.agent_params.critic_layer_norm=true --set learner_node.n_step=3 --set learner_node.agent_params.noise_sigma=0.3"
  [r11_r7_tn005_s005]="--set learner_node.updates_per_step=4.0 --set learner_node.agent_params.critic_layer_norm=true --set learner_node.n_step=3 --set learner_node.agent_params.target_noise=0.05 --set learner_node.agent_params.noise_sigma=0.05"
  [r13_r7_buffer10k]="--set learner_node.updates_per_step=4.0 --set learner_node.agent_params.critic_layer_norm=true --set learner_node.n_step=3 --set learner_node.buffer_capacity=10000"
  [r14_r7_residual]="--set learner_node.updates_per_step=4.0 --set learner_node.agent_params.critic_layer_norm=true --set learner_node.n_step=3 --set learner_node.agent_params.residual=true"
  [r15_r7_residual_noburn]="--set learner_node.updates_per_step=4.0 --set learner_node.agent_params.critic_layer_norm=true --set learner_node.n_step=3 --set learner_node.agent_params.residual=true --set learner_node.warmup_steps=0"
  [r12_r7_tn005]="--set learner_node.updates_per_step=4.0 --set learner_node.agent_params.critic_layer_norm=true --set learner_node.n_step=3 --set learner_node.agent_params.target_noise=0.05"
  [r9_n3_burnin_utd4_ln_s02]="--set learner_node.updates_per_step=4.0 --set learner_node.agent_params.critic_layer_norm=true --set learner_node.n_step=3 --set learner_node.agent_params.noise_sigma=0.2"
)
[ ${#VARIANTS[@]} -gt 0 ] || VARIANTS=(r1_burnin_utd2 r2_noburn_utd2 r3_mc_burnin_utd2 r4_mc_noburn_utd2 r5_n3_burnin_utd2
                                        r6_burnin_utd4_ln r7_n3_burnin_utd4_ln r8_n3_burnin_utd4_ln_s03
                                        r9_n3_burnin_utd4_ln_s02 r11_r7_tn005_s005 r12_r7_tn005
                                        r13_r7_buffer10k r14_r7_residual r15_r7_residual_noburn)
for v in "${VARIANTS[@]}"; do
  [ -n "${SETS[$v]+x}" ] || { echo "unknown variant $v; known: ${!SETS[*]}" >&2; exit 2; }
  run="$OUT/$v/seed$SEED"
  mkdir -p "$run"
  extra=()
  [[ $v == *noburn* ]] || extra=("${WITH_BURN_IN[@]}")
  # shellcheck disable=SC2086
  $KUKA train --config "$BASE" --episodes 1500 --seed "$SEED" --out "$run" "${extra[@]}" ${SETS[$v]} > "$run/train.log" 2>&1
  for split in default test; do
    $KUKA evaluate --checkpoint "$run" --split $split --episodes "$EVAL" --json "$run/eval_$split.json" > "$run/eval_$split.log"
  done
  echo "$v seed $SEED: $(grep "success rate" "$run/eval_default.log") | held-out: $(grep "success rate" "$run/eval_test.log")"
done
