# Where the model's time goes: model-only steps of METHOD (default inpaint_tgul, batch 16, width 16,
# clips of 100 frames) in the default layout, with cuDNN's algorithm search, and with the 3D
# convolutions in channels-last layout (alone and with the search), each with its top kernels. The
# four JSON files are also kept in $HOME/prof, where acceptance.sh's PRE_ARGS=auto reads them.
set -x
export PYTHONPATH=$PWD${PYTHONPATH:+:$PYTHONPATH}
M=${METHOD:-inpaint_tgul}
A="--device cuda --model-only --methods $M --batch-size 16 --steps ${STEPS:-8} --profile ${TOP:-12}"
python benchmarks/train.py $A --out $OUT/model_default.json 2>&1 | grep -v Warning | cut -c1-400
python benchmarks/train.py $A --cudnn-benchmark --out $OUT/model_cudnn.json 2>&1 | grep -v Warning | cut -c1-400
python benchmarks/train.py $A --channels-last --out $OUT/model_channels_last.json 2>&1 | grep -v Warning | cut -c1-400
python benchmarks/train.py $A --channels-last --cudnn-benchmark --out $OUT/model_channels_last_cudnn.json 2>&1 | grep -v Warning | cut -c1-400
mkdir -p $HOME/prof && cp $OUT/model_*.json $HOME/prof/
