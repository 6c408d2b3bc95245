#!/usr/bin/env bash
# A training run carried from one GPU session to the next (a run outlives no machine; its corpus
# regenerates identically from the same command, so only the run directory has to travel):
#   run_parts.sh pack RUN_DIR        (there) RUN_DIR's last.pt, metrics and logs as parts of at
#                                    most 15 MiB in $OUT/run_parts/ (they come back with the call;
#                                    a width-16 pose run with Adam's moments is about 35 MB)
#   run_parts.sh unpack PARTS RUN_DIR (there, in a later session) the carried parts (a folder
#                                    named in the call's carry, e.g. .devruns/NAME, git-ignored)
#                                    put back as RUN_DIR, so that learnability.sh resumes it from
#                                    its last epoch (same spec, same epochs)
set -euo pipefail
cmd=${1:?pack or unpack}
case "$cmd" in
  pack)
    run=${2:?run directory}; mkdir -p "$OUT/run_parts"
    tar -cf - -C "$(dirname "$run")" "$(basename "$run")/last.pt" \
      $(cd "$(dirname "$run")" && ls "$(basename "$run")"/{metrics.json,log.jsonl} 2>/dev/null) \
      | split -b 15M -d - "$OUT/run_parts/part."
    (cd "$OUT/run_parts" && sha256sum part.* > SHA256SUMS)
    ls -la "$OUT/run_parts" ;;
  unpack)
    parts=${2:?the carried parts}; run=${3:?run directory}; mkdir -p "$(dirname "$run")"
    (cd "$parts" && sha256sum -c SHA256SUMS)
    tmp=$(mktemp -d); cat "$parts"/part.* | tar -x -C "$tmp"
    rm -rf "$run"; mv "$tmp"/* "$run"; rmdir "$tmp"
    ls -la "$run" ;;
  *) echo "usage: run_parts.sh pack RUN_DIR | unpack PARTS RUN_DIR" >&2; exit 2 ;;
esac
