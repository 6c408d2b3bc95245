# Pretraining throughput: model-only vs the train loop from disk, steady state (after epoch 1).
# TRAIN_ARGS adds flags (e.g. "--cudnn-benchmark"), TAG a suffix to the JSON's name.
set -x
export PYTHONPATH=$PWD${PYTHONPATH:+:$PYTHONPATH}
python benchmarks/train.py --device cuda --workers 8 --sequences 16 --frames 600 --batch-size 16 --epochs 4 --steps 8 --methods ${METHODS:-inpaint_tgul simclr_tgul moco_tgul byol_tgul cpc_tgul} $TRAIN_ARGS --out $OUT/train_throughput${TAG}.json 2>&1 | grep --line-buffered -v Warning
