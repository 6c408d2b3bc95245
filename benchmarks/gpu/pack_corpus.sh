#!/usr/bin/env bash
# pack_corpus.sh CORPUS [NAME]: a corpus of this machine for the GPU machine, without the wheels or
# a regeneration there: CORPUS (its directory, named NAME there, default its basename) xz-packed in
# two parts under the 64 MiB a device call carries, .devwheels/NAME_a and .devwheels/NAME_b (git-
# ignored), with tqdm (train needs it; the GPU machine has torch, numpy and h5py but not tqdm) in
# the second. Prints the two calls to make one right after another; the second unpacks the corpus
# to $HOME/NAME and puts tqdm on PYTHONPATH, ready for e.g. pretrain_vs_random.sh with
# DATA=$HOME/NAME. A corpus that packs to 58 MB or less (a lowres 2 x 4 corpus: 50 MB) goes in one
# part with tqdm, .devwheels/NAME_a, for one call (unless FIRST_MB is set). Corpora over 120 MB
# packed do not fit two calls: the script says so and stops.
# FIRST_MB (default: half) sizes the first part, so that it can ride with another call's carry:
# beside the second Warp part (.devwheels/w2, 38 MB), .benchdata and the working tree (a call's
# 64 MiB include the tree) there is room for FIRST_MB=20, and a render job and a training job then
# need three calls in all (w1; w2 + NAME_a and the render job; NAME_b and the training job).
set -euo pipefail
src=${1:?usage: pack_corpus.sh CORPUS [NAME]}
name=${2:-$(basename "$src")}
[ -f "$src/manifest.json" ] || { echo "pack_corpus.sh: $src is not a corpus (no manifest.json)" >&2; exit 2; }
case ${FIRST_MB:-0} in *[!0-9]*) echo "pack_corpus.sh: FIRST_MB must be a whole number of MB (got $FIRST_MB)" >&2; exit 2;; esac
a=.devwheels/${name}_a; b=.devwheels/${name}_b
tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT
tar -C "$(dirname "$src")" -cf - --transform "s,^$(basename "$src"),$name," "$(basename "$src")" | xz -T0 -3 > "$tmp/c.tar.xz"
size=$(stat -c %s "$tmp/c.tar.xz")
[ "$size" -le 120000000 ] || { echo "pack_corpus.sh: $src packs to $size bytes, over the 120 MB of two calls" >&2; exit 2; }
tqdm_dir=$(.venv/bin/python -c "import os, tqdm; print(os.path.dirname(tqdm.__file__))")
with_tqdm() { cp -r "$tqdm_dir" "$1/"; find "$1" -name __pycache__ -prune -exec rm -rf {} +; }  # DIR: tqdm into it, no bytecode
if [ "${FIRST_MB:-0}" = 0 ] && [ "$size" -le 58000000 ]; then  # one call: the part, tqdm and the tree
  rm -rf "$a" "$b"; mkdir -p "$a/site"
  mv "$tmp/c.tar.xz" "$a/part.00"
  with_tqdm "$a/site"
  du -sh "$a"
  echo "one call: carry [\"$a\"]: mkdir -p \$HOME/site && cp -r $a/site/tqdm \$HOME/site/ && xz -dc $a/part.00 | tar -x -C \$HOME && export PYTHONPATH=\$PWD:\$HOME/site && ..."
  exit 0
fi
first=$(( ${FIRST_MB:-0} * 1000000 )); [ "$first" -gt 0 ] || first=$(( (size + 1) / 2 ))
[ $(( size - first )) -le 60000000 ] || { echo "pack_corpus.sh: the second part would be $(( size - first )) bytes, over 60 MB; raise FIRST_MB" >&2; exit 2; }
[ "$first" -lt "$size" ] || { echo "pack_corpus.sh: FIRST_MB=${FIRST_MB} is not below the packed size ($size bytes)" >&2; exit 2; }
head -c "$first" "$tmp/c.tar.xz" > "$tmp/part.00"; tail -c +$(( first + 1 )) "$tmp/c.tar.xz" > "$tmp/part.01"
rm -rf "$a" "$b"; mkdir -p "$a" "$b/site"  # only now that both parts are good
mv "$tmp/part.00" "$a/"; mv "$tmp/part.01" "$b/"
with_tqdm "$b/site"
du -sh "$a" "$b"
echo "call 1: carry [\"$a\"]: mkdir -p \$HOME/cw && cp $a/part.00 \$HOME/cw/"
echo "call 2: carry [\"$b\"]: mkdir -p \$HOME/site && cp $b/part.01 \$HOME/cw/ && cp -r $b/site/tqdm \$HOME/site/ && cat \$HOME/cw/part.* | xz -dc | tar -x -C \$HOME && rm \$HOME/cw/part.* && export PYTHONPATH=\$PWD:\$HOME/site && ..."
