#!/usr/bin/env bash
# The GPU check (<= 8 min on one GPU): planner speed on the GPU vs one CPU thread, EfficientNet-Lite0 images/s
# and the house env's steps/s with it on the GPU, 200 paper-size pretraining steps with a falling loss, 5 GRPO
# iterations with the planner on the GPU, then the whole test suite (CUDA tests included). Figures go to $OUT
# (default runs/gpu_check), a summary to $OUT/summary.json.
#
#   bash benchmarks/gpu_check.sh            # on a GPU machine (device=cuda)
#   bash benchmarks/gpu_check.sh --cpu      # the same steps at small sizes on the CPU (a dry run of the script)
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-$( [ -x .venv/bin/python ] && echo .venv/bin/python || echo python )}
OUT=${OUT:-runs/gpu_check}
mkdir -p "$OUT"
if [ "${1:-}" = "--cpu" ]; then
  DEV=cpu; MODEL=tiny; PRE_STEPS=4; RFT_ITERS=1; BENCH="--config tiny --batch 4 --reps 1 --cpu-reps 1"
  TESTS="tests/runtime/test_device.py tests/stages/test_cuda.py tests/stages/test_device_flow.py"
  PRE_EXTRA="pretrain.num_collect_episodes=8 pretrain.val_samples=4 pretrain.report_samples=4"
  RGB="--sizes 64 --threads 1 --batch 2 --reps 1"; ENV="--num-envs 2 --steps 2"; ENV_SIZE=64
else
  DEV=cuda; MODEL=paper; PRE_STEPS=200; RFT_ITERS=5; BENCH="--config paper --batch 32 --text-len 80 --nodes 30"
  TESTS=""; PRE_EXTRA="pretrain.num_collect_episodes=200 pretrain.val_samples=50 pretrain.report_samples=50"
  RGB="--sizes 224 128 64 --threads 1 --batch 32 --reps 3"; ENV="--num-envs 32 --steps 15"; ENV_SIZE=224
  $PY -c "import torch; assert torch.cuda.is_available(), 'no GPU'; print(torch.cuda.get_device_name(0))"
fi
t0=$(date +%s)
echo "== 1. planner forward+backward, $DEV vs one CPU thread"
$PY benchmarks/bench_planner_device.py $BENCH --device $DEV --json "$OUT/planner.json"
echo "== 1b. EfficientNet-Lite0 view encoder on $DEV (images/s by input side, fp32/bf16, NCHW/NHWC)"
$PY benchmarks/bench_rgb_encoder.py $RGB --device $DEV --json "$OUT/rgb_encoder.json"
echo "== 1c. house env steps/s with EfficientNet-Lite0 (${ENV_SIZE}², bf16, NHWC) on $DEV"
$PY benchmarks/bench_env.py speed $ENV --encoders efficientnet_lite0 --perception device=$DEV \
  efficientnet_input_size=$ENV_SIZE efficientnet_bf16=true efficientnet_channels_last=true | tee "$OUT/env_efficientnet.txt"
echo "== 2. stage=pretrain model=$MODEL, $PRE_STEPS steps on the house world"
$PY -m etp_rl.train stage=pretrain model=$MODEL device=$DEV pretrain.num_steps=$PRE_STEPS \
  pretrain.val_every=$PRE_STEPS $PRE_EXTRA hydra.run.dir="$OUT/pretrain"
echo "== 3. stage=rft, $RFT_ITERS iterations of group rollouts, planner on $DEV"
$PY -m etp_rl.train stage=rft model=$MODEL device=$DEV init_from="$OUT/pretrain" rft.num_iters=$RFT_ITERS \
  rft.eval_every=$RFT_ITERS rft.eval_episodes=8 hydra.run.dir="$OUT/rft"
t1=$(date +%s)
echo "== 4. the test suite (CUDA tests included)"
$PY -m pytest -q -p no:cacheprovider $TESTS 2>&1 | tee "$OUT/pytest.txt" | tail -15 || true
t2=$(date +%s)
$PY - "$OUT" "$((t1 - t0))" "$((t2 - t1))" <<'PYEOF'
import json, sys
from pathlib import Path
out = Path(sys.argv[1])
rows = [json.loads(l) for l in (out / "pretrain" / "metrics.jsonl").read_text().splitlines() if l.strip()]
k = max(1, len(rows) // 10)
first = sum(r["train/loss"] for r in rows[:k]) / k
last = sum(r["train/loss"] for r in rows[-k:]) / k
rft = [json.loads(l) for l in (out / "rft" / "metrics.jsonl").read_text().splitlines() if l.strip()]
rgb = json.loads((out / "rgb_encoder.json").read_text())["rows"]
summary = {"planner": json.loads((out / "planner.json").read_text()),
           "efficientnet_env_steps_per_s_max": max(r["env_steps_per_s"] for r in rgb if r["encoder"] != "fast"),
           "env_with_efficientnet": (out / "env_efficientnet.txt").read_text().strip().splitlines()[-1],
           "pretrain": {"steps": len(rows), "loss_first_10pct": first, "loss_last_10pct": last, "falling": last < first,
                        "s_per_step": sum(r["time/iter_s"] for r in rows) / len(rows)},
           "rft": {"iterations": len(rft), "reward": [r["train/reward"] for r in rft],
                   "s_per_iter": sum(r["time/iter_s"] for r in rft) / len(rft)},
           "pytest": (out / "pytest.txt").read_text().strip().splitlines()[-1],
           "seconds": {"steps_1_to_3": int(sys.argv[2]), "tests": int(sys.argv[3])}}
(out / "summary.json").write_text(json.dumps(summary, indent=2))
print(json.dumps(summary, indent=2))
PYEOF
