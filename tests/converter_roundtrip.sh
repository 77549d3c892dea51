#!/usr/bin/env bash
# converter_roundtrip.sh SOURCE_DIR SHARED_DIR WORK_DIR TEST_BINARY
# Builds a fake official checkpoint from the key list, converts it, and runs the C++ check.
# Exits 77 (skipped) without the key list or without a python3 that has torch.
set -euo pipefail
source_dir=$1 shared_dir=$2 work=$3 test_binary=$4
tsv="$shared_dir/docs/outdoor_ds_state_dict_keys.tsv"
[ -f "$tsv" ] || { echo "skipped: $tsv not available"; exit 77; }
python=""
for candidate in /usr/bin/python3 python3; do
  if "$candidate" -c 'import torch' 2>/dev/null; then python=$candidate; break; fi
done
[ -n "$python" ] || { echo "skipped: no python3 with torch (Debian python3-torch)"; exit 77; }
mkdir -p "$work"
"$python" "$source_dir/tests/make_fake_loftr_ckpt.py" "$tsv" "$work/outdoor_ds.ckpt" \
  --checksums "$work/outdoor_ds.sums"
"$python" "$source_dir/scripts/convert_loftr_ckpt.py" "$work/outdoor_ds.ckpt" \
  "$work/outdoor_ds.safetensors"
LOFLAT_CONVERTED_WEIGHTS="$work/outdoor_ds.safetensors" \
LOFLAT_CONVERTED_SUMS="$work/outdoor_ds.sums" \
  "$test_binary" --gtest_filter='ConvertedCheckpoint.*'
