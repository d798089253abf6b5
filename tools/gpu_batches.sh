#!/usr/bin/env bash
# Several tools/gpu_quick.sh batches at once in one lent-GPU call, each with its own sequences, rows,
# seeds and overrides (gpu_quick.sh runs one set of rows on every sequence it is given). Run through
# tools/gpu_session.sh, which installs Warp and the project:
#
#   BATCHES='office|office_harsh|A0,A1|0,1|mapping.iters=30;living|living_shaky living_harsh|A0|0|' \
#     bash tools/gpu_session.sh 'bash tools/gpu_batches.sh'
#
# BATCHES: ';'-separated batches NAME|SEQUENCES|VARIANTS|SEEDS|EXTRA_SETS (sequences and extra sets
# space-separated). The sequences are simulated once into SUITE (default /tmp/motiongs-quick; those already
# there are kept, so a later call on the same warm machine simulates nothing). Each batch runs in
# RUNS_ROOT/NAME (default /tmp/motiongs-quick-runs/NAME; the maps stay there for `motiongs eval
# --refine-poses` in a later call). What gpu_quick.sh writes for each batch comes back packed, as the
# lent machine returns at most 8 files: $OUT/batches.tgz (NAME/results.md, NAME/runs.tgz,
# NAME/common_<sequence>.txt, NAME/batch.log) and each report again as $OUT/NAME.md. JOBS (default 16)
# is shared out by the batches' run counts (sequences x variants x seeds), at least one slot each (an
# even share once left a batch of 18 runs queueing on 12 slots beside one of 6); FINAL_REFINE,
# BUDGET_MIN, DEVICE, REFINE_POSES and KEEP_MAPS pass through to gpu_quick.sh (REFINE_POSES=N scores
# every batch's finished runs with refined poses in the same call, while the maps exist; REFINE below is
# for maps a batch of an earlier call on the same warm machine left).
#
# REFINE: space-separated run folders under RUNS_ROOT kept from an earlier call (NAME/SEQUENCE/ROW[.seedK]),
# scored meanwhile with `motiongs eval RUN --refine-poses REFINE_STEPS (default 100) --no-lpips` against
# SUITE/SEQUENCE, each under REFINE_TIMEOUT_S (default 480) s: $OUT/refined.tgz holds each run's printed
# table and metrics.json as refined/NAME_SEQUENCE_ROW.{txt,metrics.json}. BATCHES may be empty then.
# Exit 3 before anything runs where warp or motiongs does not import (a bare machine).
set -uo pipefail
BATCHES=${BATCHES:-} REFINE=${REFINE:-}
if [[ -z $BATCHES && -z $REFINE ]]; then
  echo "set BATCHES and/or REFINE (see the header of $0)" >&2; exit 2
fi
if ! python3 -c "import warp, motiongs" 2> /dev/null; then  # a lent machine given back meanwhile is bare
  echo "warp or motiongs is not importable here: on a fresh lent machine, run through tools/gpu_session.sh" \
       "(which installs both), or export PYTHONPATH=/tmp/site on the warm one it set up" >&2; exit 3
fi
export DEVICE=${DEVICE:-cuda}
suite=${SUITE:-/tmp/motiongs-quick} runs_root=${RUNS_ROOT:-/tmp/motiongs-quick-runs}

refined=$(mktemp -d /tmp/motiongs-refined.XXXXXX)
refine_pids=()
for r in $REFINE; do
  name=${r//\//_} seq=$(cut -d/ -f2 <<< "$r")
  if [[ ! -f $runs_root/$r/map.ply ]]; then
    echo "no map to refine: $runs_root/$r/map.ply not found" | tee "$refined/$name.txt"; continue
  fi
  ( timeout "${REFINE_TIMEOUT_S:-480}" python3 -m motiongs.cli eval "$runs_root/$r" --gt "$suite/$seq" \
      --refine-poses "${REFINE_STEPS:-100}" --no-lpips --device "$DEVICE" > "$refined/$name.txt" 2>&1
    echo "refined $r: rc $?" | tee -a "$refined/$name.txt"
    cp "$runs_root/$r/metrics.json" "$refined/$name.metrics.json" ) &
  refine_pids+=($!)
done

IFS=';' read -ra batches <<< "$BATCHES"
n_runs() {  # runs of one batch: sequences x variants x seeds (gpu_quick.sh's default seeds 0,1,2)
  local seqs=$1 variants=$2 seeds=${3:-0,1,2}
  echo $(( $(wc -w <<< "$seqs") * $(wc -w <<< "${variants//,/ }") * $(wc -w <<< "${seeds//,/ }") ))
}
runs=() total=0  # runs[i]: batch i's run count
for b in "${batches[@]}"; do
  IFS='|' read -r _ seqs variants seeds _ <<< "$b"
  n=$(n_runs "$seqs" "$variants" "$seeds")
  runs+=("$n") total=$(( total + n ))
done
(( total >= 1 )) || total=1

missing=()
for b in "${batches[@]}"; do
  IFS='|' read -r _ seqs _ _ _ <<< "$b"
  for s in $seqs; do
    [[ -f $suite/$s/meta.yaml || " ${missing[*]} " == *" $s "* ]] || missing+=("$s")
  done
done
if (( ${#missing[@]} )); then
  list=$(mktemp /tmp/motiongs-batches-list.XXXXXX.yaml)
  { echo "sequences:"; for s in "${missing[@]}"; do echo "  - $s"; done; } > "$list"
  python3 -m motiongs.cli simulate "$suite" --suite --suite-list "$list" --device "$DEVICE" --frames 30 --time 2>&1 | tail -4
  rm -f "$list"
fi

out=$(mktemp -d /tmp/motiongs-batches-out.XXXXXX)
pids=()
for i in "${!batches[@]}"; do
  IFS='|' read -r name seqs variants seeds extra <<< "${batches[i]}"
  n=${runs[i]}
  jobs=$(( ${JOBS:-16} * n / total )); (( jobs >= 1 )) || jobs=1
  echo "batch $name: $n runs, $jobs at once"
  mkdir -p "$out/$name"
  OUT=$out/$name SUITE=$suite RUNS=$runs_root/$name SEQUENCES=$seqs VARIANTS=$variants SEEDS=$seeds \
    EXTRA_SETS=$extra JOBS=$jobs bash "$(dirname "$0")/gpu_quick.sh" > "$out/$name/batch.log" 2>&1 &
  pids+=($!)
done
rc=0
for p in "${pids[@]}"; do wait "$p" || rc=1; done
for p in "${refine_pids[@]}"; do wait "$p"; done
if [[ -n $REFINE ]]; then
  tar czf "$OUT/refined.tgz" -C "$refined" --transform 's,^\.,refined,' .
  grep -q "no map to refine\|: rc [1-9]" "$refined"/*.txt && rc=1
fi
rm -rf "$refined"
if (( ! ${#batches[@]} )); then rm -rf "$out"; exit $rc; fi
tar czf "$OUT/batches.tgz" -C "$out" .
for b in "${batches[@]}"; do
  IFS='|' read -r name _ <<< "$b"
  echo "--- $name"; tail -12 "$out/$name/batch.log"
  if [[ -f $out/$name/results.md ]]; then
    cp "$out/$name/results.md" "$OUT/$name.md"
  else
    echo "batch $name wrote no report (its batch.log is in batches.tgz)"; rc=1
  fi
done
rm -rf "$out"
exit $rc
