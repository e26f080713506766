#!/usr/bin/env bash
# How the shipped NaVAE checkpoints (campus, basel, nocol) were made. See docs/MODEL_CARD.md.
# Every step is resumable: re-running skips finished data sets and continues unfinished trainings.
#   bash semnav/assets/navae/recipe.sh            # data in data/, runs in runs/navae/
#   DATA=/tmp/d OUT=/tmp/r SHIP=0 bash semnav/assets/navae/recipe.sh
set -euo pipefail
SEMNAV=${SEMNAV:-.venv/bin/semnav}
DATA=${DATA:-data}
OUT=${OUT:-runs/navae}
SHIP=${SHIP:-1}              # 1: copy the best checkpoints into semnav/assets/navae/<variant>
EPOCHS=${EPOCHS:-40}            # = training.epochs, what shipped
PN_EPOCHS=${PN_EPOCHS:-6}       # = training.pointnet_epochs

datagen() {  # profile worlds samples-per-world seed out
  if [ -f "$5/manifest.json" ]; then echo "data $5 exists"; return; fi
  "$SEMNAV" datagen --profile "$1" --worlds "$2" --samples-per-world "$3" --seed "$4" --out "$5" --workers 2 --no-progress
}
datagen campus 8 300 1 "$DATA/campus"
datagen unseen 3 100 1001 "$DATA/unseen"

"$SEMNAV" train pointnet --data "$DATA/campus" --out "$OUT/pointnet" --epochs "$PN_EPOCHS" --device auto --resume
for v in campus basel nocol; do
  case $v in
    campus) extra=() ;;
    basel) extra=(--set training.loss=musevae) ;;
    nocol) extra=(--set training.collision_loss=false) ;;
  esac
  "$SEMNAV" train navae --data "$DATA/campus" --pointnet "$OUT/pointnet/best" --out "$OUT/$v" \
    --epochs "$EPOCHS" --device auto --resume "${extra[@]}"
  "$SEMNAV" evaluate generator --checkpoint "$OUT/$v/best" --data "$DATA/unseen" --json "$OUT/$v/eval_unseen.json" "${extra[@]}" >/dev/null
  if [ "$SHIP" = 1 ]; then
    mkdir -p "semnav/assets/navae/$v"
    cp "$OUT/$v/best/weights.safetensors" "$OUT/$v/best/config.json" "$OUT/$v/best/meta.json" "semnav/assets/navae/$v/"
    cp "$OUT/$v/eval_unseen.json" "semnav/assets/navae/$v/eval_unseen.json"
  fi
done
