#!/usr/bin/env bash
# A one-node Slurm cluster on this machine, for real: submits a shipped study through
# `sortie fleet --slurm N`, waits for the array and the merge job, and compares the merged
# folder byte for byte with a one-machine run of the same study. Then deletes one shard,
# resubmits with `--resume` (only that shard runs) and compares again.
#
# Prints `identical` and exits 0 only when every file of both merged folders equals the
# one-machine run's. Installs Slurm and munge (Debian packages) if missing; every daemon
# runs from a temporary folder on its own ports and munge socket, and is stopped by the
# PID it wrote when the script ends, whatever happens. Nothing else running is touched.
#
#   bash deploy/slurm/test-local.sh                 # builds target/release/sortie if needed
#   SORTIE_BIN=target/debug/sortie bash deploy/slurm/test-local.sh
#   STUDY=missions/fleet-demo.toml SHARDS=4 bash deploy/slurm/test-local.sh
#
# Needs root (the daemons run as root, munged as user munge) and SORTIE_DATA_DIR (or the
# default ../shared/data) holding the APC table of the study's vehicle.
set -euo pipefail
cd "$(dirname "$0")/../.."
ROOT=$(pwd)
STUDY=${STUDY:-missions/fleet-demo.toml}
SHARDS=${SHARDS:-4}
WAIT_S=${WAIT_S:-100}
t_start=$(date +%s.%N)

say() { echo "test-local: $*"; }
fail() { echo "test-local: FAILED: $*" >&2; exit 1; }
elapsed() { awk -v a="$1" -v b="$(date +%s.%N)" 'BEGIN { printf "%.1f", b - a }'; }

[ "$(id -u)" = 0 ] || fail "run as root (slurmd and slurmctld run as root here)"

# --- the sortie binary --------------------------------------------------------------
if [ -n "${SORTIE_BIN:-}" ]; then
  BIN=$(realpath "$SORTIE_BIN")
else
  cargo build --release --locked
  BIN=$ROOT/target/release/sortie
fi
[ -x "$BIN" ] || fail "no sortie binary at $BIN"

# --- Slurm and munge ----------------------------------------------------------------
PATH=$PATH:/usr/sbin:/sbin
if ! command -v slurmctld >/dev/null || ! command -v slurmd >/dev/null \
  || ! command -v sbatch >/dev/null || ! command -v munged >/dev/null; then
  say "installing slurmctld slurmd slurm-client munge"
  apt-get update -qq
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
    slurmctld slurmd slurm-client munge >/dev/null
fi
id munge >/dev/null 2>&1 || fail "the munge package's user 'munge' is missing"

# --- a private cluster in a temporary folder ----------------------------------------
TMP=$(mktemp -d /tmp/sortie-slurm.XXXXXX)
chmod 755 "$TMP"
PIDS=()   # daemons started here, in start order
cleanup() {
  local rc=$?
  set +e
  if [ -n "${SLURM_CONF:-}" ] && [ "${#PIDS[@]}" -gt 0 ]; then
    # Our cluster runs only our jobs: cancel whatever is left before stopping slurmd.
    local left
    left=$(squeue -h -o %i 2>/dev/null | tr '\n' ' ')
    [ -n "${left// /}" ] && scancel $left 2>/dev/null && sleep 1
  fi
  local i pid
  for ((i = ${#PIDS[@]} - 1; i >= 0; i--)); do
    kill "${PIDS[i]}" 2>/dev/null
  done
  for pid in "${PIDS[@]}"; do
    for _ in $(seq 100); do  # up to 10 s; a zombie (state Z) counts as gone
      [ -e "/proc/$pid" ] || break
      [ "$(awk '{print $3}' "/proc/$pid/stat" 2>/dev/null)" = Z ] && break
      sleep 0.1
    done
    if [ -e "/proc/$pid" ] && [ "$(awk '{print $3}' "/proc/$pid/stat" 2>/dev/null)" != Z ]; then
      echo "test-local: daemon $pid did not stop; killing it" >&2
      kill -9 "$pid" 2>/dev/null
    fi
  done
  rm -rf "$TMP"
  exit "$rc"
}
trap cleanup EXIT
trap 'exit 130' INT TERM

# Starts a daemonizing program that writes PIDFILE; records its PID once it is up.
# The PID is checked against the program's name so that a stale file is never trusted.
start_daemon() {
  local name=$1 pidfile=$2
  shift 2
  "$@" || fail "$name did not start (logs in $TMP)"
  for _ in $(seq 100); do
    if [ -s "$pidfile" ]; then
      local pid
      pid=$(cat "$pidfile")
      if [ "$(cat "/proc/$pid/comm" 2>/dev/null)" = "$name" ]; then
        PIDS+=("$pid")
        return 0
      fi
    fi
    sleep 0.1
  done
  tail -n 20 "$TMP"/*.log "$TMP"/munge/*.log >&2 2>/dev/null || true
  fail "$name wrote no PID file $pidfile"
}

# Two free TCP ports on 127.0.0.1 for slurmctld and slurmd (6817/6818 if free).
port_free() { ! (exec 3<>"/dev/tcp/127.0.0.1/$1") 2>/dev/null; }
PORTS=()
for p in 6817 6818 $(seq 26817 26899); do
  port_free "$p" && PORTS+=("$p")
  [ "${#PORTS[@]}" = 2 ] && break
done
[ "${#PORTS[@]}" = 2 ] || fail "no free ports for slurmctld and slurmd"

# munge: its own key, socket, log and PID file, run as user munge.
M=$TMP/munge
mkdir -p "$M"
head -c 1024 /dev/urandom >"$M/munge.key"
chown -R munge:munge "$M"
chmod 755 "$M"   # munged wants the socket folder searchable by all
chmod 600 "$M/munge.key"
start_daemon munged "$M/munged.pid" runuser -u munge -- /usr/sbin/munged \
  --socket="$M/munge.socket" --key-file="$M/munge.key" --log-file="$M/munged.log" \
  --pid-file="$M/munged.pid" --seed-file="$M/munged.seed"
munge -S "$M/munge.socket" -n | unmunge -S "$M/munge.socket" >/dev/null \
  || fail "munge does not round-trip a credential"

# slurm.conf (SLURM-LOCAL.md): loopback addresses, no cgroups, no accounting.
NODE_LINE=$(slurmd -C 2>/dev/null | head -n 1)
case $NODE_LINE in NodeName=*) ;; *) fail "slurmd -C printed no node line: $NODE_LINE" ;; esac
NODE=$(echo "$NODE_LINE" | sed 's/^NodeName=\([^ ]*\).*/\1/')
mkdir -p "$TMP/state" "$TMP/spool"
export SLURM_CONF=$TMP/slurm.conf
cat >"$SLURM_CONF" <<EOF
ClusterName=sortie-local
SlurmctldHost=$NODE(127.0.0.1)
SlurmctldPort=${PORTS[0]}
SlurmdPort=${PORTS[1]}
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$M/munge.socket
SlurmUser=root
SlurmdUser=root
StateSaveLocation=$TMP/state
SlurmdSpoolDir=$TMP/spool
SlurmctldPidFile=$TMP/slurmctld.pid
SlurmdPidFile=$TMP/slurmd.pid
SlurmctldLogFile=$TMP/slurmctld.log
SlurmdLogFile=$TMP/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
MpiDefault=none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
JobCompType=jobcomp/none
DependencyParameters=kill_invalid_depend
MinJobAge=600
ReturnToService=2
SchedulerType=sched/backfill
$NODE_LINE NodeAddr=127.0.0.1 State=UNKNOWN
PartitionName=local Nodes=$NODE Default=YES MaxTime=INFINITE State=UP
EOF
start_daemon slurmctld "$TMP/slurmctld.pid" slurmctld -f "$SLURM_CONF"
start_daemon slurmd "$TMP/slurmd.pid" slurmd -f "$SLURM_CONF"
for _ in $(seq 200); do
  [ "$(sinfo -h -o %T 2>/dev/null)" = idle ] && break
  sleep 0.1
done
[ "$(sinfo -h -o %T 2>/dev/null)" = idle ] || {
  tail -n 20 "$TMP/slurmctld.log" "$TMP/slurmd.log" >&2
  fail "the node did not come up idle: $(sinfo -h -o '%T %E' 2>&1)"
}
say "cluster up (node $NODE, ports ${PORTS[*]}) in $(elapsed "$t_start") s"

# Waits for job $1 to end; fails unless it COMPLETED.
wait_job() {
  local id=$1 what=$2 state="" t0
  t0=$(date +%s)
  while [ $(($(date +%s) - t0)) -lt "$WAIT_S" ]; do
    state=$(squeue -h -t all -j "$id" -o %T 2>/dev/null | head -n 1)
    case $state in
      COMPLETED) return 0 ;;
      FAILED | CANCELLED* | TIMEOUT | NODE_FAIL | OUT_OF_MEMORY | BOOT_FAIL | DEADLINE)
        break ;;
    esac
    sleep 0.5
  done
  echo "test-local: $what job $id: ${state:-unknown} after $(($(date +%s) - t0)) s" >&2
  for f in "$WORK"/logs/*.out; do [ -f "$f" ] && { echo "== $f" >&2; tail -n 20 "$f" >&2; }; done
  squeue -h -t all -o '%i %j %T %r' >&2 || true
  fail "$what job $id did not complete"
}

# Submits through `sortie fleet --slurm`, echoes the merge job id.
submit() {
  local log=$TMP/submit.out
  "$BIN" fleet "$STUDY" --out "$OUT" --slurm "$SHARDS" "$@" >"$log" 2>&1 \
    || { cat "$log" >&2; fail "sortie fleet --slurm failed"; }
  sed 's/^/  /' "$log" >&2
  sed -n 's/^merge job \([0-9][0-9]*\).*/\1/p' "$log"
}

# Every file of $2 equals $1's (same names, same bytes).
same_files() {
  local a=$1 b=$2
  diff <(cd "$a" && find . -type f | sort) <(cd "$b" && find . -type f | sort) >&2 \
    || { echo "test-local: $b holds other files than $a" >&2; return 1; }
  local f
  while read -r f; do
    cmp "$a/$f" "$b/$f" >&2 || return 1
  done < <(cd "$a" && find . -type f | sort)
}

SAMPLES=$(sed -n 's/^samples *= *\([0-9][0-9]*\).*/\1/p' "$STUDY" | head -n 1)
OUT=$TMP/results/fleet
WORK=$OUT.work

# 1. The whole study on the cluster: N array tasks, then the merge job.
t0=$(date +%s.%N)
merge=$(submit)
[ -n "$merge" ] || fail "no merge job id printed"
wait_job "$merge" merge
t_slurm=$(elapsed "$t0")
say "slurm: $SAMPLES samples, $SHARDS shards on 2 CPUs, submit to merged in $t_slurm s" \
  "($(awk -v n="$SAMPLES" -v t="$t_slurm" 'BEGIN { printf "%.1f", n / t }') samples/s)"

# 2. The same study on one machine, two threads (the cluster is idle meanwhile).
t0=$(date +%s.%N)
"$BIN" fleet "$STUDY" --out "$TMP/one" --threads 2 >"$TMP/one.out" 2>"$TMP/one.err" \
  || { cat "$TMP/one.err" >&2; fail "the one-machine run failed"; }
t_one=$(elapsed "$t0")
say "one machine --threads 2: $t_one s ($(grep -o '[0-9.]* samples/s' "$TMP/one.err"))"
same_files "$TMP/one" "$OUT" || fail "the merged folder differs from the one-machine run"

# 3. A lost shard: only it is resubmitted, and the new merge gives the same bytes.
rm -rf "$WORK/shards/2"
rm -rf "$OUT"
merge=$(submit --resume)
grep -q '^#SBATCH --array=2$' "$WORK/array.sbatch" || fail "--resume did not run only shard 2"
wait_job "$merge" "resumed merge"
same_files "$TMP/one" "$OUT" || fail "the resumed merge differs from the one-machine run"

say "total $(elapsed "$t_start") s"
echo identical
