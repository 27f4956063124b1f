#!/usr/bin/env bash
# ctest "Slurm.JobArrayRendersTheSequence": starts a real single-node Slurm
# cluster on this machine (munge, slurmctld, slurmd from Debian's
# slurm-wlm, configured for localhost in a temporary directory), submits a
# 4-task job array rendering an 8-frame sequence through farm/spangle-farm,
# waits, checks every frame against the same frames rendered in one
# process (byte-identical files: both --reproducible, so no date, host or
# render time in the headers), and stops the daemons it started.
# Exit 77 (ctest: skipped, with the reason printed) where it cannot run.
#   tests/slurm_array.sh SPANGLE_BINARY SOURCE_DIR
set -euo pipefail
spangle="$1"
src="$2"
skip() { echo "SKIPPED: $*" >&2; exit 77; }
for b in munged slurmctld slurmd sbatch squeue scontrol; do
  command -v "$b" >/dev/null || PATH="$PATH:/usr/sbin" command -v "$b" >/dev/null ||
    skip "$b is not installed (apt install slurm-wlm munge; .ci/setup installs them)"
done
export PATH="$PATH:/usr/sbin"
[ "$(id -u)" = 0 ] || skip "the daemons are started as root here (run the suite as root, as CI does)"

t="$(mktemp -d /tmp/spangle-slurm.XXXXXX)"
chmod 755 "$t"
pids=()
cleanup() {
  for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done
  [ -f "$t/slurmd.pid" ] && kill "$(cat "$t/slurmd.pid")" 2>/dev/null || true
  [ -f "$t/slurmctld.pid" ] && kill "$(cat "$t/slurmctld.pid")" 2>/dev/null || true
  [ -f "$t/munged.pid" ] && kill "$(cat "$t/munged.pid")" 2>/dev/null || true
  sleep 0.5
  rm -rf "$t"
}
trap cleanup EXIT

# munge with its own key and socket.
dd if=/dev/urandom of="$t/munge.key" bs=1024 count=1 status=none
chmod 400 "$t/munge.key"
munged --force --key-file="$t/munge.key" --socket="$t/munge.sock" --pid-file="$t/munged.pid" \
  --log-file="$t/munged.log" --seed-file="$t/munged.seed" || skip "munged would not start: $(tail -2 "$t/munged.log" 2>/dev/null)"

host="$(hostname -s)"
cpus="$(nproc)"
port=$((17000 + RANDOM % 2000))
mkdir -p "$t/state" "$t/spool"
cat >"$t/slurm.conf" <<CONF
ClusterName=spangletest
SlurmctldHost=$host(127.0.0.1)
SlurmctldPort=$port
SlurmdPort=$((port + 1))
AuthType=auth/munge
AuthInfo=socket=$t/munge.sock
CredType=cred/munge
SlurmUser=root
SlurmdUser=root
StateSaveLocation=$t/state
SlurmdSpoolDir=$t/spool
SlurmctldPidFile=$t/slurmctld.pid
SlurmdPidFile=$t/slurmd.pid
SlurmctldLogFile=$t/slurmctld.log
SlurmdLogFile=$t/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
MpiDefault=none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
SchedulerType=sched/backfill
NodeName=$host NodeAddr=127.0.0.1 CPUs=$cpus State=UNKNOWN
PartitionName=test Nodes=$host Default=YES MaxTime=INFINITE State=UP
CONF
export SLURM_CONF="$t/slurm.conf"
slurmctld -f "$SLURM_CONF" || skip "slurmctld would not start: $(tail -3 "$t/slurmctld.log" 2>/dev/null)"
slurmd -f "$SLURM_CONF" -N "$host" || skip "slurmd would not start: $(tail -3 "$t/slurmd.log" 2>/dev/null)"
for i in $(seq 1 60); do
  state="$(sinfo -h -o %T 2>/dev/null | head -1 || true)"
  case "$state" in idle*|mix*|alloc*) break ;; esac
  sleep 0.5
done
case "$state" in idle*|mix*|alloc*) ;; *) skip "the Slurm node did not come up (state '$state'): $(tail -3 "$t/slurmd.log" 2>/dev/null)" ;; esac

# The sequence: 8 frames in one RIB.
mkdir -p "$t/farm" "$t/one"
for i in 1 2 3 4 5 6 7 8; do
  cat <<RIB
FrameBegin $i
Display "shot.####.exr" "openexr" "rgba"
Format 64 48 1
PixelSamples 2 2
Projection "perspective" "fov" [40]
Translate 0 0 5
WorldBegin
LightSource "distantlight" 1 "from" [1 1 -2]
Surface "plastic"
Translate $(awk "BEGIN { print ($i - 4) * 0.2 }") 0 0
Sphere 1 -1 1 360
WorldEnd
FrameEnd
RIB
done >"$t/seq.rib"
cp "$t/seq.rib" "$t/farm/" && cp "$t/seq.rib" "$t/one/"
chmod -R a+rwX "$t"

# On the farm: 4 array tasks, waited for, then every frame checked.
(cd "$t/farm" && SPANGLE="$spangle" timeout 180 "$src/farm/spangle-farm" --tasks 4 --wait --frames 1-8 seq.rib shot.####.exr -- --reproducible) ||
  { echo "farm run failed; logs:" >&2; tail -n 5 "$t"/farm/logs/* "$t/slurmctld.log" >&2 || true; exit 1; }
# In one process.
(cd "$t/one" && "$spangle" render seq.rib --frames 1-8 -q --reproducible)
n=0
for i in 1 2 3 4 5 6 7 8; do
  f="shot.000$i.exr"
  cmp "$t/farm/$f" "$t/one/$f" || { echo "frame $i differs between the farm and one process" >&2; exit 1; }
  n=$((n + 1))
done
tasks="$(ls "$t"/farm/logs/task-*.log | wc -l)"
echo "Slurm: 8 frames rendered by a 4-task job array ($tasks task logs: $(cat "$t"/farm/logs/task-*.log | grep -c '^task ')), identical to one process"
[ "$n" = 8 ] && [ "$tasks" = 4 ]
