#!/usr/bin/env bash
# Renders deploy/k8s/fleet-jobs.yaml for one study: an Indexed Job of N shards and a merge
# Job, on stdout. Paths are the containers' (the claim is mounted at /work).
#
#   bash deploy/k8s/render.sh --image REGISTRY/sortie:TAG --study /work/study/fleet-demo.toml \
#     --shards 16 [--name fleet-demo] [--parallelism 16] [--threads 1] [--pvc sortie-work] \
#     [--out /work/results/NAME] [--data /work/data] [--retries 3] > jobs.yaml
#
# Refuses (exit 2, naming the option) values that are not valid in the manifest.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)

usage() { sed -n '2,8p' "$0" | sed 's/^# \{0,1\}//' >&2; }
die() { echo "render.sh: $*" >&2; exit 2; }

name="" image="" study="" shards="" parallelism="" threads=1 pvc=sortie-work out="" \
  data=/work/data retries=3
while [ $# -gt 0 ]; do
  [ $# -ge 2 ] || { usage; die "$1: missing value"; }
  case $1 in
    --name) name=$2 ;;
    --image) image=$2 ;;
    --study) study=$2 ;;
    --shards) shards=$2 ;;
    --parallelism) parallelism=$2 ;;
    --threads) threads=$2 ;;
    --pvc) pvc=$2 ;;
    --out) out=$2 ;;
    --data) data=$2 ;;
    --retries) retries=$2 ;;
    *) usage; die "$1: unknown option" ;;
  esac
  shift 2
done

[ -n "$image" ] || die "--image: required (an image with sortie on PATH and /bin/sh)"
[ -n "$study" ] || die "--study: required (the study file's path inside the container)"
[ -n "$shards" ] || die "--shards: required (the number of shards N)"
if [ -z "$name" ]; then
  name=$(basename "$study" .toml | tr 'A-Z_.' 'a-z--')
fi
parallelism=${parallelism:-$shards}
out=${out:-/work/results/$name}

# A DNS-1123 label, short enough for "-shards" and the pods' "-<index>-<hash>" suffixes.
[[ $name =~ ^[a-z0-9]([a-z0-9-]{0,38}[a-z0-9])?$ ]] \
  || die "--name: \"$name\": expected 1–40 lower-case letters, digits or '-', not starting or ending with '-'"
[[ $pvc =~ ^[a-z0-9]([a-z0-9.-]{0,251}[a-z0-9])?$ ]] \
  || die "--pvc: \"$pvc\": expected a claim name (lower-case letters, digits, '-', '.')"
[[ $image =~ ^[A-Za-z0-9][A-Za-z0-9._/:@+-]*$ ]] \
  || die "--image: \"$image\": expected an image reference without spaces or quotes"
for opt in shards parallelism threads; do
  v=${!opt}
  [[ $v =~ ^[1-9][0-9]{0,5}$ ]] || die "--$opt: \"$v\": expected a whole number ≥ 1"
done
[[ $retries =~ ^[0-9]{1,4}$ ]] || die "--retries: \"$retries\": expected a whole number ≥ 0"
[ "$parallelism" -le "$shards" ] || die "--parallelism: $parallelism is more than --shards $shards"
for opt in study out data; do
  v=${!opt}
  [[ $v =~ ^/[A-Za-z0-9._/+-]*$ ]] \
    || die "--$opt: \"$v\": expected an absolute path inside the container (letters, digits, '._/+-')"
done

sed -e "s|@NAME@|$name|g" -e "s|@IMAGE@|$image|g" -e "s|@STUDY@|$study|g" \
  -e "s|@SHARDS@|$shards|g" -e "s|@PARALLELISM@|$parallelism|g" -e "s|@THREADS@|$threads|g" \
  -e "s|@PVC@|$pvc|g" -e "s|@OUT@|$out|g" -e "s|@DATA@|$data|g" -e "s|@RETRIES@|$retries|g" \
  "$here/fleet-jobs.yaml"
