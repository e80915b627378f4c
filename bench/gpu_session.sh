#!/usr/bin/env bash
# One GPU session, run from the repository root on the device machine once warp imports
# (see README, "GPU"): the CUDA tests, the benchmark and the render loop, logs under $OUT.
set -uo pipefail
OUT=${OUT:-/tmp/vsynth-gpu}
mkdir -p "$OUT"
export PYTHONUNBUFFERED=1
nvidia-smi --query-gpu=name,memory.total,clocks.max.memory,clocks.max.sm,power.limit --format=csv | tee "$OUT/card.txt"
python3 -c "import warp, torch, cupy; print('warp', warp.config.version, 'torch', torch.__version__, 'cupy', cupy.__version__)" | tee -a "$OUT/card.txt"
timeout "${TESTS_S:-240}" python3 -m pytest -q -p no:cacheprovider -rs \
  tests/test_dense.py tests/test_render.py tests/test_correction.py 2>&1 | tee "$OUT/tests-cuda.log"
timeout "${RENDER_S:-90}" python3 -m bench.render_loop --device cuda --sweeps 7 2>&1 | tee "$OUT/render-loop-cuda.log"
timeout "${BENCH_S:-330}" python3 -m bench --device cuda --sizes ${SIZES:-1e5 1e6 4e6 16e6 64e6} \
  --ks ${KS:-1 9 32} --out "$OUT/results-cuda.json" 2>&1 | tee "$OUT/bench-cuda.log"
