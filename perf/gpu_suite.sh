#!/usr/bin/env bash
# The GPU measurements gi-bench still owes, in one run of about 12 minutes on one CUDA GPU.
#
#   perf/gpu_suite.sh [--cpu-test] [--stages env,tiers,render,scaling,train] [--train-data DIR] OUT
#
# Stages (each under its own time limit, so the whole run is bounded; a stage that fails or runs out of time is
# reported and the next one runs):
#   env      the GPU (nvidia-smi), Python, torch and CUDA, and which of Mitsuba / OpenUSD import
#   tiers    the analytic tiers of the reference estimator (tests/render/test_estimator.py and the multi-bounce
#            radiosity tier) with GI_BENCH_RENDER_DEVICE=cuda, i.e. on Mitsuba's cuda_ad_rgb variant
#   render   one `paper` train scene's references on CUDA (gi-bench generate --render-device cuda): paths/s,
#            against the CPU figure of perf/RESULTS.md
#   scaling  gi-bench scaling --device cuda from 1k scene points up to the first out-of-memory: lte (paper preset)
#            and renderformer (paper preset, attention kernels math and efficient): the VRAM scaling curves
#   train    gi-bench train of lte at the paper size on CUDA for about 5 minutes (--time-limit-s): steps/s and
#            peak GPU memory; the data is --train-data DIR, else 4 v1 train scenes generated here
# Everything goes under OUT: one folder per stage, summary.md (what to read first) and bundle.tar.gz (all of it,
# to bring back). --cpu-test runs the same stages on the CPU at tiny sizes in about a minute or two (what the test
# suite checks); it measures nothing worth recording.
#
# The Python used is $PYTHON, else .venv/bin/python where it exists, else python3; gi-bench runs from this
# checkout (PYTHONPATH), so it need not be installed. Every stage needs torch; tiers and render also need mitsuba,
# usd-core and gi-bench's other dependencies (pyproject.toml): a stage whose imports fail is reported as skipped.
set -u -o pipefail

usage() { echo "usage: perf/gpu_suite.sh [--cpu-test] [--stages LIST] [--train-data DIR] OUT" >&2; exit 2; }

MODE=gpu
STAGES=env,tiers,render,scaling,train
TRAIN_DATA=
OUT=
while [ $# -gt 0 ]; do
  case "$1" in
    --cpu-test) MODE=cpu-test ;;
    --stages) [ $# -ge 2 ] || usage; STAGES=$2; shift ;;
    --train-data) [ $# -ge 2 ] || usage; TRAIN_DATA=$2; shift ;;
    -h|--help) sed -n '2,24p' "$0"; exit 0 ;;
    -*) echo "gpu_suite: unknown option $1" >&2; usage ;;
    *) [ -z "$OUT" ] || usage; OUT=$1 ;;
  esac
  shift
done
[ -n "$OUT" ] || usage
for s in ${STAGES//,/ }; do
  case "$s" in env|tiers|render|scaling|train) ;; *) echo "gpu_suite: unknown stage '$s'; choose from env,tiers,render,scaling,train" >&2; exit 2 ;; esac
done
if [ -n "$TRAIN_DATA" ] && [ ! -f "$TRAIN_DATA/manifest.json" ]; then
  echo "gpu_suite: --train-data $TRAIN_DATA holds no gi-bench dataset (no manifest.json); pass a gi-bench generate folder" >&2
  exit 2
fi
if [ -e "$OUT" ] && [ -n "$(ls -A "$OUT" 2>/dev/null)" ]; then
  echo "gpu_suite: $OUT is not empty; give a new folder" >&2
  exit 2
fi

REPO=$(cd "$(dirname "$0")/.." && pwd)
if [ -n "${PYTHON:-}" ]; then PY=$PYTHON
elif [ -x "$REPO/.venv/bin/python" ]; then PY=$REPO/.venv/bin/python
else PY=python3; fi
export PYTHONPATH="$REPO${PYTHONPATH:+:$PYTHONPATH}" PYTHONUNBUFFERED=1
mkdir -p "$OUT"
OUT=$(cd "$OUT" && pwd)
gi() { "$PY" -m gi_bench.cli "$@"; }

if [ "$MODE" = gpu ]; then
  DEVICE=cuda; RENDER_PRESET=paper; MODEL_PRESET=paper
  PRIMITIVES=1e3,4e3,1.6e4,6.4e4,2.56e5,1.024e6,4.096e6,1.6384e7
  # seconds per stage: 10 + 110 + 110 + 150 + 330 = 710 s, under 12 minutes
  T_ENV=10; T_TIERS=110; T_RENDER=110; T_SCALING=150; T_TRAIN=330; TRAIN_S=290; POINT_S=60; LOG_EVERY=5
  TIER_K=
else
  DEVICE=cpu; RENDER_PRESET=tiny; MODEL_PRESET=tiny
  PRIMITIVES=1e3,4e3
  T_ENV=30; T_TIERS=300; T_RENDER=300; T_SCALING=300; T_TRAIN=300; TRAIN_S=20; POINT_S=120; LOG_EVERY=1
  TIER_K="furnace_box or point_under_rectangular_light"
fi

STATUS="$OUT/stages.tsv"
printf 'stage\tstatus\tseconds\n' > "$STATUS"
has_stage() { case ",$STAGES," in *",$1,"*) return 0 ;; *) return 1 ;; esac; }

# run_stage NAME LIMIT_S COMMAND...: the command's output to OUT/NAME/log.txt; its status to stages.tsv
run_stage() {
  local name=$1 limit=$2; shift 2
  mkdir -p "$OUT/$name"
  local t0=$SECONDS rc status
  echo "== $name (limit ${limit} s)"
  timeout --kill-after=10 "$limit" bash -c '"$@"' stage "$@" > "$OUT/$name/log.txt" 2>&1
  rc=$?
  case $rc in
    0) status=ok ;;
    124|137) status="timed out after ${limit} s" ;;
    3) status="skipped: $(tail -n 1 "$OUT/$name/log.txt")" ;;
    *) status="failed (exit $rc)" ;;
  esac
  printf '%s\t%s\t%s\n' "$name" "$status" "$((SECONDS - t0))" >> "$STATUS"
  echo "   $status, $((SECONDS - t0)) s"
  tail -n 3 "$OUT/$name/log.txt" | sed 's/^/   | /'
}

# needs MODULE...: exit 3 (skipped) naming the first module that does not import
needs() {
  "$PY" - "$@" <<'EOF'
import importlib, sys
for name in sys.argv[1:]:
    try:
        importlib.import_module(name)
    except Exception as exc:  # noqa: BLE001 - any import failure skips the stage
        print(f"{name} does not import here ({type(exc).__name__}: {exc}); install gi-bench's dependencies")
        sys.exit(3)
EOF
}

stage_env() {
  if command -v nvidia-smi >/dev/null 2>&1; then
    nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv
  else
    echo "nvidia-smi: not found"
  fi
  "$PY" - <<'EOF'
import platform
print("python", platform.python_version())
try:
    import torch
    print("torch", torch.__version__, "cuda", torch.version.cuda, "available", torch.cuda.is_available())
    if torch.cuda.is_available():
        p = torch.cuda.get_device_properties(0)
        print("device", p.name, f"{p.total_memory / 2**30:.1f} GiB")
except Exception as exc:  # noqa: BLE001
    print("torch: does not import:", exc)
for name in ("mitsuba", "pxr", "scipy", "pyarrow"):
    try:
        __import__(name)
        print(name, "imports")
    except Exception as exc:  # noqa: BLE001
        print(name, "does not import:", type(exc).__name__, exc)
try:
    from gi_bench.render.backend import load_mitsuba
    print("mitsuba variant (auto):", load_mitsuba("auto")[2].variant)
except Exception as exc:  # noqa: BLE001
    print("mitsuba variant: none:", exc)
EOF
}

stage_tiers() {
  needs mitsuba pytest hypothesis || return $?
  cd "$REPO" && GI_BENCH_RENDER_DEVICE=$DEVICE "$PY" -m pytest -q -p no:cacheprovider -o addopts="" \
    --junitxml="$OUT/tiers/junit.xml" tests/render/test_estimator.py tests/render/test_radiosity_tier.py \
    ${TIER_K:+-k "$TIER_K"}
}

stage_render() {
  needs mitsuba pxr || return $?
  gi generate --preset "$RENDER_PRESET" --split train --num-scenes 1 --render-device "$DEVICE" \
    --out "$OUT/render/data"
}

stage_scaling() {
  needs torch || return $?
  gi scaling --out "$OUT/scaling/lte" --models lte --preset "$MODEL_PRESET" --device "$DEVICE" \
    --primitives "$PRIMITIVES" --repeats 1 --timeout-s "$POINT_S" || return $?
  gi scaling --out "$OUT/scaling/renderformer" --models renderformer --kernels math,efficient \
    --preset "$MODEL_PRESET" --device "$DEVICE" --primitives "$PRIMITIVES" --repeats 1 --timeout-s "$POINT_S"
}

stage_train() {
  needs torch pyarrow || return $?
  local data=$TRAIN_DATA
  if [ -z "$data" ]; then
    needs mitsuba pxr || return $?
    data=$OUT/train/data
    gi generate --preset v1 --split train --num-scenes 4 --render-device "$DEVICE" --out "$data" || return $?
  fi
  gi train --model lte --preset "$MODEL_PRESET" --data "$data" --out "$OUT/train/run/model.pt" \
    --device "$DEVICE" --steps 100000 --warmup-steps 100 --val-every 0 --checkpoint-every 100000 --log-every "$LOG_EVERY" \
    --time-limit-s "$TRAIN_S"
}

# the stages run under `timeout` in a child bash: it needs the functions and settings
export MODE DEVICE RENDER_PRESET MODEL_PRESET PRIMITIVES TRAIN_S POINT_S LOG_EVERY TIER_K TRAIN_DATA REPO PY OUT
export -f gi needs stage_env stage_tiers stage_render stage_scaling stage_train

echo "gpu_suite: mode $MODE, stages $STAGES, python $PY, out $OUT"
has_stage env && run_stage env "$T_ENV" stage_env
has_stage tiers && run_stage tiers "$T_TIERS" stage_tiers
has_stage render && run_stage render "$T_RENDER" stage_render
has_stage scaling && run_stage scaling "$T_SCALING" stage_scaling
has_stage train && run_stage train "$T_TRAIN" stage_train

"$PY" "$REPO/perf/gpu_suite_report.py" --mode "$MODE" "$OUT" > "$OUT/summary.md" 2> "$OUT/report-errors.txt" ||
  echo "gpu_suite: the report failed (see $OUT/report-errors.txt)" >&2
# the render and train datasets are regenerated from their commands; everything else travels
BUNDLE=$(mktemp "${TMPDIR:-/tmp}/gpu_suite.XXXXXX")
tar czf "$BUNDLE" -C "$OUT" --exclude=./render/data/scenes --exclude=./train/data/scenes \
  --exclude=./train/run/model.pt . && mv "$BUNDLE" "$OUT/bundle.tar.gz"
cat "$OUT/summary.md"
# exit 0 when every asked-for stage passed, 1 otherwise (summary.md says which)
! grep -v -P '^stage\t|\tok\t' "$STATUS" | grep -q .
