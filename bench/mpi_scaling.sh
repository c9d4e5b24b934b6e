#!/usr/bin/env bash
# 1 vs 2 MPI ranks for `zhskin bake` (docs/scaling.md), side by side in one run, alternating:
#   plain-2t   zhskin bake --threads 2                 (the single-process bake)
#   mpi-1x2t   mpirun -np 1 zhskin bake --mpi --threads 2
#   mpi-2x1t   mpirun -np 2 zhskin bake --mpi --threads 1
#   plain-1t   zhskin bake --threads 1                 (one core)
# Prints wall and CPU seconds (user+sys of all processes) and traced rays per wall second
# and per CPU second, and checks every output equals the plain bake byte for byte.
# Usage: bench/mpi_scaling.sh [ZHSKIN] [CHARACTER] [FRAMES] [RAYS] [ROUNDS]
set -euo pipefail
ZHSKIN=${1:-build/zhskin}
CHAR=${2:-/usr/share/assimp/models/X/BCN_Epileptic.X}
FRAMES=${3:-24}
RAYS=${4:-1024}
ROUNDS=${5:-2}
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
MPIRUN=${MPIRUN:-mpirun -q --oversubscribe}
OUT=$(mktemp -d)
trap 'rm -rf "$OUT"' EXIT
VERTS=$("$ZHSKIN" info "$CHAR" | awk '/^vertices:/ {print $2}')
RAYS_TOTAL=$(( FRAMES * VERTS * RAYS / 2 ))
echo "machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //'), load $(cut -d' ' -f1-3 /proc/loadavg)"
echo "job: $CHAR, $FRAMES frames x $VERTS vertices x $((RAYS / 2)) traced rays = $RAYS_TOTAL rays"
printf '%-9s %5s %8s %8s %12s %12s\n' run round wall_s cpu_s Mrays/wall_s Mrays/cpu_s
run() {  # name round command...
  local name=$1 round=$2; shift 2
  local t
  t=$( { /usr/bin/time -f '%e %U %S' "$@" -o "$OUT/$name.zhbake" > /dev/null; } 2>&1 | tail -1)
  read -r wall user sys <<< "$t"
  awk -v n="$name" -v r="$round" -v w="$wall" -v u="$user" -v s="$sys" -v R="$RAYS_TOTAL" \
    'BEGIN { printf "%-9s %5d %8.2f %8.2f %12.2f %12.2f\n", n, r, w, u + s, R / w / 1e6, R / (u + s) / 1e6 }'
  if [ "$name" != plain-2t ]; then cmp -s "$OUT/$name.zhbake" "$OUT/plain-2t.zhbake" || { echo "$name differs from plain-2t"; exit 1; }; fi
}
COMMON=(bake "$CHAR" --frames "$FRAMES" --rays "$RAYS")
for r in $(seq 1 "$ROUNDS"); do
  run plain-2t "$r" "$ZHSKIN" "${COMMON[@]}" --threads 2
  run mpi-1x2t "$r" $MPIRUN -np 1 "$ZHSKIN" "${COMMON[@]}" --threads 2 --mpi
  run mpi-2x1t "$r" $MPIRUN -np 2 "$ZHSKIN" "${COMMON[@]}" --threads 1 --mpi
  run plain-1t "$r" "$ZHSKIN" "${COMMON[@]}" --threads 1
done
echo "load after: $(cut -d' ' -f1-3 /proc/loadavg)"
