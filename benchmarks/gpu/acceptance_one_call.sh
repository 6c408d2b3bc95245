# The issue-6 acceptance in one call (for a short device budget): acceptance.sh STEP=1 with WARM=1
# (kernels compiled on a tiny corpus, then the corpus of CORPUS_ARGS with GPU utilisation sampled,
# then PRE_SECONDS of inpaint_tgul pretraining), then STEP=2 without further pretraining: pose from
# random init and from the checkpoint for SPECS, with TASK_ARGS, until TASK_SECONDS run out.
mkdir -p $HOME/dw $HOME/site && cp .devwheels/p3/* $HOME/dw/ && cat $HOME/dw/chunk.* | xz -dc | tar -x -C $HOME/site
nvidia-smi --query-gpu=name --format=csv,noheader
STEP=1 WARM=1 PRE_EPOCHS=100 bash benchmarks/gpu/acceptance.sh 2>&1 | grep -v "^{\|^ \|^}" | tail -30
tail -1 $HOME/runs/inpaint_tgul/log.jsonl
PHASE=pose STEP=2 timeout ${TASK_SECONDS:-240} bash benchmarks/gpu/acceptance.sh 2>&1 | tail -20
