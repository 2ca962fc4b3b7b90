#!/bin/bash
# The fine 40 % runs 2 and 3 (seeds 3, 4, float32) as two plain `ibframe run` processes, one
# thread each, side by side; checkpoints every 10 min of wall time, the newest two kept. Seeds
# after OUT run those instead (runs 4 and 5 of the seed's six: seeds 5 6).
# Run again to resume each from its newest checkpoint (the output file is appended to).
# Pause both with `kill -STOP $(cat OUT/seed*/pid)`, go on with `kill -CONT ...`.
#
#     bash validation/measured/2026-12-25/whole_blood/wb40_fine_4runs/run_pair.sh OUT [SEED ...]
#
# (2026-12-25 the pair ran in OUT = /tmp/ens/wb40_fine_s34, from a clone of the repository.)
set -eu
out=${1:?give the output folder}
shift
seeds=("$@")
[ ${#seeds[@]} -eq 0 ] && seeds=(3 4)
root=$(cd "$(dirname "$0")/../../../../.." && pwd)
cd "$root"
for s in "${seeds[@]}"; do
  d=$out/seed$s; mkdir -p "$d"
  ck=$(ls "$d"/*.ckpt.h5 2>/dev/null | sort | tail -1 || true)
  extra=()
  [ -n "$ck" ] && extra=(--restart "$ck")
  nohup ibframe run examples/whole_blood_40_fine.toml --set seed=$s \
    --set lbm.precision='"float32"' --set checkpoint.wall_interval='"10 min"' \
    --set checkpoint.keep=2 --threads 1 --no-progress --output "$d" "${extra[@]}" \
    >> "$d/log.txt" 2>&1 &
  echo $! > "$d/pid"
done
