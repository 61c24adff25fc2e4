#!/usr/bin/env bash
# Records digests.sha256: the SHA-256 of every data file (CSV, JSON, Parquet; not plots,
# not the manifest) of the runs in runs.txt, on 1 and 2 threads, made by SORTIE_BIN.
# Only for a change that is meant to change results: say which and why in its commit.
#   SORTIE_BIN=target/debug/sortie bash tests/cli/golden/record.sh
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
cd "$here/../../.."
bin="$(realpath "${SORTIE_BIN:-target/debug/sortie}")"
tmp="$(mktemp -d)"; trap 'rm -rf "$tmp"' EXIT
for t in 1 2; do
  grep -v '^#' "$here/runs.txt" | while read -r name args; do
    [ -n "$name" ] || continue
    out="$tmp/t$t/$name"
    args="${args//\{out\}/$out}"; args="${args//\{threads\}/$t}"
    # shellcheck disable=SC2086
    RAYON_NUM_THREADS=$t "$bin" $args >/dev/null 2>&1 || [ $? -eq 1 ]
  done
done
(cd "$tmp" && find . -type f \( -name '*.csv' -o -name '*.json' -o -name '*.parquet' \) \
   ! -name '.sortie-manifest.json' | sed 's#^\./##' | LC_ALL=C sort | xargs sha256sum) \
  > "$here/digests.sha256"
echo "wrote $here/digests.sha256 ($(wc -l < "$here/digests.sha256") files)"
