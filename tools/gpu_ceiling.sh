#!/usr/bin/env bash
# One lent-GPU call (< 10 min): how high can the map's PSNR go at the TRUE poses, against the length of the
# final colour refinement? A sequence of the harsh suite is simulated there, then tools/map_at_truth.py maps it
# at its true exposure poses for A0, A0 fed the sharp frames, A1 and A5, the refinement scored every EVERY
# iterations (its curve in the log), at each working resolution of DOWNSCALES. docs/results-log.md section 1
# (twenty-ninth session) reads the curves. Run through tools/gpu_session.sh; DEVICE=cpu for a dry run.
set -uo pipefail
DEVICE=${DEVICE:-cuda:0}
SEQ=${SEQ:-living_harsh}
DATA=${DATA:-data/gpu}
REFINE=${REFINE:-3000}
EVERY=${EVERY:-500}
ITERS=${ITERS:-100}
DOWNSCALES=${DOWNSCALES:-2 1}
KEYFRAMES=${KEYFRAMES:-0,3,6,9,12}
EVAL=${EVAL:-1,4,7,10}
ROWS=${ROWS:-a0 a0-sharp a1 a5}
SETS=${SETS:-}  # extra "key=value ..." overrides for every row, e.g. mapping.densify_on_photometric=true
TAG=${TAG:-}    # appended to the log names, to tell runs with SETS or MOTION apart
MOTION=${MOTION:-geodesic}  # the blur model's sub-frames: eq. 2's geodesic, or "true" (map_at_truth --motion)
OUT=${OUT:-/tmp/gpu_ceiling}
mkdir -p "$OUT"
printf "sequences: [%s]\n" "$SEQ" > "$OUT/list.yaml"
[[ -d $DATA/$SEQ ]] || motiongs simulate "$DATA" --suite --suite-list "$OUT/list.yaml" --frames 30 --device "$DEVICE"
for ds in $DOWNSCALES; do
  n0=$([[ $ds == 1 ]] && echo 9 || echo 5)  # the paper's n0 at full size; the CPU tables' 5 at 160x120
  for row in $ROWS; do
    extra=()
    [[ $row == *-sharp ]] && extra=(--set system.input=sharp)
    for kv in $SETS; do extra+=(--set "$kv"); done
    echo "=== $SEQ downscale $ds n0 $n0 $row$TAG $SETS motion $MOTION"
    python tools/map_at_truth.py "$DATA/$SEQ" --config "ablation/${row%-sharp}.yaml" --device "$DEVICE" \
      --iters "$ITERS" --keyframes "$KEYFRAMES" --eval-frames "$EVAL" --score-every "$EVERY" --motion "$MOTION" \
      --set system.downscale="$ds" --set blur.n0="$n0" --set mapping.final_refine_iters="$REFINE" "${extra[@]}" \
      2>&1 | tee "$OUT/${SEQ}_ds${ds}_${row}${TAG}.log" | grep -v "^keyframe"
  done
done
