#!/usr/bin/env bash
# One lent-GPU call (under 10 minutes): the CPU tables' setting of docs/results-log.md section 1 (the paper's
# 100 tracking iterations, section 3's reduced mapping schedule at 160x120, the first 15 frames) on the
# harsh sequences, over several seeds, then the rows scored on their shared frames. Run through
# tools/gpu_session.sh, which installs Warp and the project:
#
#   bash tools/gpu_session.sh 'bash tools/gpu_quick.sh'
#
# Environment: SEQUENCES (default living_harsh office_harsh), VARIANTS (default A0,A1,A2-map,A2,A5-map),
# SEEDS (default 0,1,2), FINAL_REFINE (final refinement steps, default 20), JOBS (default 16), BUDGET_MIN
# (minutes after which no run starts and running ones stop, resumable; default 6), DEVICE (default cuda),
# SUITE (a folder that already holds the sequences: no simulation), EXTRA_SETS (space-separated KEY=VALUE
# overrides after the settings above, e.g. "mapping.iters=30"), REFINE_POSES (N: each finished run also
# scored with its eval poses refined N steps on the ground truth, the report's "PSNR, poses refined",
# inside the same time budget; default none), KEEP_MAPS (space-separated run-folder names, e.g. "A0-gap-last
# A0-gap-last.seed1": their map.ply on every sequence also come back, for tools/track_gap.py or
# tools/render_gap.py on another machine; default none). Writes $OUT/results.md, $OUT/runs.tgz (the runs'
# small files; with KEEP_MAPS, those maps too) and $OUT/common_<sequence>.txt (tools/common_frames.py over
# the finished runs).
set -uo pipefail
SEQUENCES=${SEQUENCES:-living_harsh office_harsh}
DEVICE=${DEVICE:-cuda}
suite=${SUITE:-/tmp/motiongs-quick} runs=${RUNS:-/tmp/motiongs-quick-runs}
# each call its own list: two calls at once that share RUNS must not read each other's sequences
list=$(mktemp /tmp/motiongs-quick-list.XXXXXX.yaml)
trap 'rm -f "$list"' EXIT
mkdir -p "$suite" "$runs"
{ echo "sequences:"; for s in $SEQUENCES; do echo "  - $s"; done; } > "$list"
if [[ -z ${SUITE:-} ]]; then
  python3 -m motiongs.cli simulate "$suite" --suite --suite-list "$list" --device "$DEVICE" --frames 30 --time 2>&1 | tail -4
fi
sets=()
for kv in blur.n0=5 tracking.iters=100 keyframes.overlap=0.9 keyframes.translation=0.08 keyframes.min_translation=0.05 \
  keyframes.window=5 mapping.init_iters=60 mapping.iters=5 mapping.densify_every=30 mapping.final_refine_iters=${FINAL_REFINE:-20} \
  system.downscale=2 system.max_frames=15 system.eval_every=1 ${EXTRA_SETS:-}; do sets+=(--set "$kv"); done
python3 tools/run_suite.py --suite-dir "$suite" --suite-list "$list" --out "$runs" --device "$DEVICE" \
  --jobs "${JOBS:-16}" --budget-min "${BUDGET_MIN:-6}" --results "$OUT/results.md" \
  --variants "${VARIANTS:-A0,A1,A2-map,A2,A5-map}" --seeds "${SEEDS:-0,1,2}" "${sets[@]}" \
  ${REFINE_POSES:+--refine-poses "$REFINE_POSES"} 2>&1 | grep -v Warp | tail -30
kept=()
for row in ${KEEP_MAPS:-}; do
  for s in $SEQUENCES; do [[ -f $runs/$s/$row/map.ply ]] && kept+=("./$s/$row/map.ply"); done
done
# the maps named are added after the small files: tar's first matching --exclude would drop them
tar cf "$runs/.small.tar" -C "$runs" --exclude=renders --exclude='*.ply' --exclude='*.pt' --exclude='*.png' \
  --exclude=.small.tar .
(( ${#kept[@]} )) && tar rf "$runs/.small.tar" -C "$runs" "${kept[@]}"
gzip -c "$runs/.small.tar" > "$OUT/runs.tgz" && rm -f "$runs/.small.tar"
for s in $SEQUENCES; do
  finished=()
  for m in "$runs/$s"/*/metrics.json; do [[ -f $m ]] && finished+=("$(dirname "$m")"); done
  if (( ${#finished[@]} )); then
    timeout 90 python3 tools/common_frames.py "${finished[@]}" --device "$DEVICE" > "$OUT/common_$s.txt" 2>&1
  fi
done
