#!/usr/bin/env bash
# Slurm integration test: a real single-node Slurm cluster on the local machine.
# Installs slurm-wlm and munge when missing, starts munged, slurmctld and
# slurmd for one node on localhost, submits studies/quick.toml as an array of
# 4 shards plus the dependent merge job (rollmap slurm --submit), waits for
# them (bounded), checks that the merged map equals a single-machine run, and
# stops the daemons it started. Exits non-zero, saying why, when any step fails.
set -euo pipefail
cd "$(dirname "$0")/.."
ROLLMAP="$PWD/target/release/rollmap"
[ -x "$ROLLMAP" ] || cargo build --release -q
SHARDS=4
TIMEOUT_S=600

need=()
for pkg in slurm-wlm munge; do dpkg -s "$pkg" >/dev/null 2>&1 || need+=("$pkg"); done
if [ ${#need[@]} -gt 0 ]; then
  echo "slurm-integration: installing ${need[*]}"
  apt-get update -qq
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${need[@]}" >/dev/null
fi

BASE=$(mktemp -d /tmp/rollmap-slurm.XXXXXX)
chmod 755 "$BASE"
HOST=$(hostname -s)
NCPU=$(nproc)
MEM=$(( $(awk '/MemTotal/ {print $2}' /proc/meminfo) / 1024 - 1024 ))
export SLURM_CONF="$BASE/slurm.conf"
MUNGE_SOCK="$BASE/munge/munge.socket.2"
started=()

cleanup() {
  set +e
  scontrol shutdown >/dev/null 2>&1
  sleep 1
  for pidfile in "$BASE/slurmd.pid" "$BASE/slurmctld.pid" "$BASE/munge/munged.pid"; do
    [ -f "$pidfile" ] && kill "$(cat "$pidfile")" 2>/dev/null
  done
  echo "slurm-integration: daemons stopped"
  [ "${KEEP_LOGS:-1}" = 0 ] && rm -rf "$BASE"
}
trap cleanup EXIT

fail() {
  echo "slurm-integration: FAILED: $*" >&2
  for f in "$BASE"/slurmctld.log "$BASE"/slurmd.log "$BASE"/run/logs/*.out; do
    [ -f "$f" ] && { echo "--- $f"; tail -n 20 "$f"; } >&2
  done
  echo "slurm-integration: 0 passed, 1 failed"
  exit 1
}

# munge: a private key, socket and state in $BASE, run as root (--force).
mkdir -p "$BASE/munge"
dd if=/dev/urandom of="$BASE/munge/munge.key" bs=1024 count=1 status=none
chmod 400 "$BASE/munge/munge.key"
munged --force --key-file="$BASE/munge/munge.key" --socket="$MUNGE_SOCK" \
  --pid-file="$BASE/munge/munged.pid" --log-file="$BASE/munge/munged.log" --seed-file="$BASE/munge/munge.seed" \
  || fail "munged did not start"

mkdir -p "$BASE/state" "$BASE/spool"
cat > "$SLURM_CONF" <<CONF
ClusterName=rollmapci
SlurmctldHost=$HOST
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket=$MUNGE_SOCK
CredType=cred/munge
StateSaveLocation=$BASE/state
SlurmdSpoolDir=$BASE/spool
SlurmctldPidFile=$BASE/slurmctld.pid
SlurmdPidFile=$BASE/slurmd.pid
SlurmctldLogFile=$BASE/slurmctld.log
SlurmdLogFile=$BASE/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
SchedulerType=sched/backfill
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
MpiDefault=none
ReturnToService=2
SlurmctldPort=16817
SlurmdPort=16818
MinJobAge=600
NodeName=$HOST CPUs=$NCPU RealMemory=$MEM State=UNKNOWN
PartitionName=ci Nodes=$HOST Default=YES MaxTime=INFINITE State=UP
CONF

slurmctld -f "$SLURM_CONF" || fail "slurmctld did not start"
slurmd -f "$SLURM_CONF" || fail "slurmd did not start"
for _ in $(seq 60); do
  state=$(sinfo -h -n "$HOST" -o %T 2>/dev/null || true)
  [ "$state" = "idle" ] && break
  sleep 1
done
[ "${state:-}" = "idle" ] || fail "node $HOST not idle after 60 s (state: ${state:-none})"
echo "slurm-integration: single-node cluster up ($HOST, $NCPU CPUs)"

RUN="$BASE/run"
"$ROLLMAP" slurm studies/quick.toml --shards $SHARDS --out "$RUN" --backend gpu --time 00:10:00 >/dev/null
sbatch --test-only "$RUN/study-array.sbatch" >/dev/null 2>&1 || fail "sbatch --test-only refuses the generated array script"
ids=$(bash "$RUN/submit.sh") || fail "submit.sh failed"
merge_id=${ids##* }
echo "slurm-integration: submitted ($ids)"

t0=$(date +%s)
while :; do
  st=$(scontrol show job "$merge_id" 2>/dev/null | sed -n 's/.*JobState=\([A-Z_]*\).*/\1/p' | head -1)
  case "$st" in
    COMPLETED) break ;;
    FAILED|CANCELLED|TIMEOUT|NODE_FAIL|OUT_OF_MEMORY) fail "merge job $merge_id ended $st" ;;
  esac
  [ $(( $(date +%s) - t0 )) -lt $TIMEOUT_S ] || fail "jobs did not finish within $TIMEOUT_S s (merge state ${st:-unknown})"
  sleep 2
done
echo "slurm-integration: array and merge completed in $(( $(date +%s) - t0 )) s"

"$ROLLMAP" study studies/quick.toml --out "$BASE/single" --backend gpu --no-check >/dev/null
cmp "$RUN/map/map.csv" "$BASE/single/map.csv" || fail "merged map.csv differs from the single-machine run"
echo "slurm-integration: merged map.csv equals the single-machine map.csv ($(($(wc -l < "$RUN/map/map.csv") - 1)) cells)"

# Rerunning one task resumes: its checkpoint is complete, so it only rewrites outputs.
rerun=$(sbatch --parsable --array=2 "$RUN/study-array.sbatch")
for _ in $(seq 120); do
  st=$(scontrol show job "${rerun%%;*}" 2>/dev/null | sed -n 's/.*JobState=\([A-Z_]*\).*/\1/p' | head -1)
  [ "$st" = "COMPLETED" ] && break
  sleep 1
done
[ "$st" = "COMPLETED" ] || fail "resubmitted shard 2 did not complete (${st:-unknown})"
grep -q "resumed from a checkpoint" "$RUN/logs/shard-2.out" || fail "resubmitted shard 2 did not resume from its checkpoint"
echo "slurm-integration: a resubmitted shard resumed from its checkpoint"
KEEP_LOGS=0
trap - EXIT
cleanup
echo "slurm-integration: 1 passed, 0 failed"
