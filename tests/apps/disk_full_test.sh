#!/usr/bin/env bash
# A run whose disk fills up: no crash, one clear message, exit 1, summary status "failed",
# no partial file left; `--resume` once there is space again finishes to the same bits as
# a run that never stopped. The disk is a small tmpfs, mounted by root or, for anyone
# else, inside a private user and mount namespace (unshare -rm).
#   tests/apps/disk_full_test.sh GRANPACK COMPARE_SNAPSHOTS CAMPAIGN "SIZE ..."
set -euo pipefail
if [[ $(id -u) -ne 0 && -z "${GRANPACK_IN_NAMESPACE:-}" ]]; then
  GRANPACK_IN_NAMESPACE=1 exec unshare -rm --propagation private "$0" "$@"
fi
granpack=$1 compare=$2 campaign=$3 sizes=$4
scratch=$(mktemp -d /tmp/granpack-disk-full.XXXXXX)
disk=$scratch/disk
mkdir -p "$disk"
cleanup() { umount "$disk" 2>/dev/null || true; rm -rf "$scratch"; }
trap cleanup EXIT
fail() { echo "FAIL: $*"; exit 1; }

# The reference: the same campaign, never interrupted.
"$granpack" run "$campaign" --out "$scratch/reference" >/dev/null 2>&1 || fail "the reference run failed"

# Sizes at which the disk fills at different moments: in a checkpoint, in its manifest,
# in the log, in the final snapshot, in the report.
failed_at_least_once=0
for size in $sizes; do
  mount -t tmpfs -o size=$size tmpfs "$disk"
  out=$disk/run
  set +e
  "$granpack" run "$campaign" --out "$out" >"$scratch/stderr" 2>&1
  rc=$?
  set -e
  if ((rc == 0)); then
    # It fitted: nothing to learn from this size.
    umount "$disk"
    continue
  fi
  failed_at_least_once=1
  cp "$scratch/stderr" "$scratch/stderr.failed"
  ((rc == 1)) || fail "size $size: exit status $rc (expected 1): $(cat "$scratch/stderr")"
  grep -q "No space left on device" "$scratch/stderr" || fail "size $size: the message does not say the disk is full: $(cat "$scratch/stderr")"
  (( $(grep -c "granpack: error:" "$scratch/stderr") == 1 )) || fail "size $size: not one error line: $(cat "$scratch/stderr")"
  grep -q '"status": "failed"' "$out/summary.json" || fail "size $size: summary.json does not say failed: $(cat "$out/summary.json")"
  if find "$out" -name '*.tmp' | grep -q .; then fail "size $size: partial files left: $(find "$out" -name '*.tmp')"; fi
  # Space again: the same folder, on a larger disk, resumes to the same bits.
  mount -o remount,size=64m "$disk"
  "$granpack" run "$campaign" --out "$out" --resume >"$scratch/stderr" 2>&1 || fail "size $size: resume failed: $(cat "$scratch/stderr")"
  grep -q '"status": "completed"' "$out/summary.json" || fail "size $size: the resumed run is not completed"
  "$compare" "$scratch/reference/snapshots/final.h5" "$out/snapshots/final.h5" >/dev/null ||
    fail "size $size: the resumed run's final snapshot differs from the uninterrupted one"
  echo "size $size: failed cleanly (exit 1, status failed), resumed to the same bits; the message was:"
  sed 's/^/    /' "$scratch/stderr.failed"
  umount "$disk"
done
((failed_at_least_once)) || fail "the disk never filled: the sizes are too large for this campaign"
echo "disk-full test passed"
