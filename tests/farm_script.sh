#!/usr/bin/env bash
# ctest "Farm.SubmitterScript": farm/spangle-farm against a stand-in
# sbatch (a script on PATH), so it runs without Slurm or root:
#  - a refused submission (sbatch exits 1 with a message) is exit 1 with
#    sbatch's message, never "submitted";
#  - the job script asks for CPUs (a node, or --cpus N) and runs spangle
#    with that many threads and without -q, so each task's log has a line
#    per frame;
#  - with --wait, the stand-in runs the array's tasks; a task that never
#    ran leaves frames missing: exit 1 naming them; all there: exit 0.
#   tests/farm_script.sh SPANGLE_BINARY SOURCE_DIR
set -euo pipefail
spangle="$1"
src="$2"
t="$(mktemp -d /tmp/spangle-farm.XXXXXX)"
trap 'rm -rf "$t"' EXIT
fail() { echo "FAIL: $*" >&2; exit 1; }

mkdir -p "$t/bin" "$t/shot"
for i in 1 2 3 4; do
  cat <<RIB
FrameBegin $i
Display "shot.####.exr" "openexr" "rgba"
Format 32 24 1
Projection "perspective" "fov" [40]
Translate 0 0 5
WorldBegin
Surface "matte"
Translate $(awk "BEGIN { print ($i - 2) * 0.2 }") 0 0
Sphere 1 -1 1 360
WorldEnd
FrameEnd
RIB
done >"$t/shot/seq.rib"

# 1. sbatch refuses the job.
cat >"$t/bin/sbatch" <<'SB'
#!/usr/bin/env bash
echo "sbatch: error: Batch job submission failed: Invalid partition name specified" >&2
exit 1
SB
chmod +x "$t/bin/sbatch"
set +e
out="$(cd "$t/shot" && PATH="$t/bin:$PATH" SPANGLE="$spangle" "$src/farm/spangle-farm" --partition nosuch seq.rib 'shot.####.exr' 2>&1)"
code=$?
set -e
[ "$code" = 1 ] || fail "a refused submission exited $code: $out"
echo "$out" | grep -q "Invalid partition name" || fail "sbatch's reason not said: $out"
echo "$out" | grep -q "submitted" && fail "a refused submission said submitted: $out"

# 2. A stand-in that runs the array: each task in turn, with Slurm's
# variables, its output to the script's --output (%a: the task); the task
# named by $SKIP_TASK never runs (a lost node).
cat >"$t/bin/sbatch" <<'SB'
#!/usr/bin/env bash
script="${@: -1}"
cp "$script" "$FAKE_DIR/submitted.sbatch"
echo "4242"
wait=0
for a in "$@"; do [ "$a" = --wait ] && wait=1; done
[ "$wait" = 1 ] || exit 0
range="$(sed -n 's/^#SBATCH --array=0-\([0-9]*\)$/\1/p' "$script")"
log="$(sed -n 's/^#SBATCH --output=//p' "$script")"
for ((k = 0; k <= range; k++)); do
  [ "$k" = "${SKIP_TASK:-none}" ] && continue
  SLURM_ARRAY_TASK_ID=$k SLURM_ARRAY_TASK_MIN=0 SLURM_ARRAY_TASK_COUNT=$((range + 1)) SLURM_CPUS_PER_TASK=${FAKE_CPUS:-} \
    SLURM_CPUS_ON_NODE=2 bash "$script" >"${log//%a/$k}" 2>&1 || exit 1
done
SB
chmod +x "$t/bin/sbatch"
export FAKE_DIR="$t"
(cd "$t/shot" && PATH="$t/bin:$PATH" SPANGLE="$spangle" "$src/farm/spangle-farm" --tasks 2 seq.rib 'shot.####.exr') >/dev/null
s="$t/submitted.sbatch"
grep -q '^#SBATCH --exclusive$' "$s" || fail "no CPUs asked for (a node by default): $(cat "$s")"
grep -q -- '--threads "\$threads"' "$s" || fail "no --threads in the task's command: $(cat "$s")"
grep -q -- ' -q ' "$s" && fail "the task runs quietly: its log has no per-frame lines"
(cd "$t/shot" && PATH="$t/bin:$PATH" SPANGLE="$spangle" "$src/farm/spangle-farm" --tasks 2 --cpus 3 seq.rib 'shot.####.exr') >/dev/null
grep -q '^#SBATCH --cpus-per-task=3$' "$s" || fail "--cpus 3 not asked for: $(cat "$s")"
# Threads the user gave are kept, not given twice.
(cd "$t/shot" && PATH="$t/bin:$PATH" SPANGLE="$spangle" "$src/farm/spangle-farm" --tasks 2 seq.rib 'shot.####.exr' -- --threads 1) >/dev/null
[ "$(grep -o -- '--threads' "$s" | wc -l)" = 1 ] || fail "--threads given twice: $(cat "$s")"

# 3. With --wait: a lost task's frames are named (exit 1), then all of them
# rendered (exit 0), each task's log with its frames and threads.
set +e
out="$(cd "$t/shot" && PATH="$t/bin:$PATH" SPANGLE="$spangle" SKIP_TASK=1 FAKE_CPUS=2 "$src/farm/spangle-farm" --tasks 2 --cpus 2 --wait seq.rib 'shot.####.exr' 2>&1)"
code=$?
set -e
[ "$code" = 1 ] || fail "frames missing after the array, but exit $code: $out"
echo "$out" | grep -q "frames missing after the array: 2,4" || fail "the missing frames not named: $out"
grep -q "^frame 1: " "$t/shot/logs/task-0.log" || fail "no per-frame line in the task's log: $(cat "$t/shot/logs/task-0.log")"
grep -q "2 threads" "$t/shot/logs/task-0.log" || fail "the task's threads not logged: $(cat "$t/shot/logs/task-0.log")"
out="$(cd "$t/shot" && PATH="$t/bin:$PATH" SPANGLE="$spangle" FAKE_CPUS=2 "$src/farm/spangle-farm" --tasks 2 --cpus 2 --wait seq.rib 'shot.####.exr' -- --reproducible 2>&1)" ||
  fail "every frame rendered, but: $out"
grep -q -- ' --reproducible --threads "\$threads"' "$s" || fail "the options after -- are not spangle's: $(cat "$s")"
echo "$out" | grep -q "every frame is complete" || fail "$out"
grep -q "skipped" "$t/shot/logs/task-0.log" || fail "frames already complete were rendered again"
for i in 1 2 3 4; do [ -s "$t/shot/shot.000$i.exr" ] || fail "frame $i not written"; done
echo "spangle-farm: refused submission is an error; CPUs asked for and used; missing frames named"
