#!/usr/bin/env bash
# A job that outlives the call that starts it, on the same warm machine ($OUT is emptied before
# each call, so the job keeps its files under $HOME/bg/NAME; the machine is released 30 s after a
# call ends, so make the next call at once):
#   background.sh start NAME COMMAND   run the bash COMMAND detached (stdout and stderr in
#                                      $HOME/bg/NAME/log.txt, its exit status in .../rc)
#   background.sh wait NAME SECONDS    wait until it ends or SECONDS pass; print the log's tail
#   background.sh collect NAME         copy $HOME/bg/NAME (small files) to $OUT/NAME
set -euo pipefail
cmd=${1:?start, wait or collect}; name=${2:?job name}; dir="$HOME/bg/$name"
case "$cmd" in
  start)
    mkdir -p "$dir"; rm -f "$dir/rc"; printf '%s\n' "${3:?command}" > "$dir/job.sh"
    setsid nohup bash -c "cd '$PWD' && bash '$dir/job.sh' > '$dir/log.txt' 2>&1; echo \$? > '$dir/rc'" \
      > /dev/null 2>&1 < /dev/null &
    echo "started $name in $dir" ;;
  wait)
    end=$(( $(date +%s) + ${3:-540} ))
    while [ ! -f "$dir/rc" ] && [ "$(date +%s)" -lt "$end" ]; do sleep 5; done
    tail -n 25 "$dir/log.txt" 2>/dev/null || true
    if [ -f "$dir/rc" ]; then echo "$name ended: rc $(cat "$dir/rc")"; else echo "$name still running"; fi ;;
  collect)
    mkdir -p "$OUT/$name"
    (cd "$dir" && find . -type f -size -20M -print0 | tar -czf "$OUT/$name/files.tgz" --null -T -)
    cp "$dir/log.txt" "$OUT/$name/" 2>/dev/null || true
    echo "collected $name: $(du -sh "$OUT/$name" | cut -f1)" ;;
  *) echo "usage: background.sh start|wait|collect NAME ..." >&2; exit 2 ;;
esac
