#!/usr/bin/env bash
# make test-slurm: a quick-mode phase sweep through a real single-node Slurm cluster.
#
# Installs Slurm and munge from Debian if missing, starts munged, slurmctld and slurmd as root
# without systemd (everything under one scratch directory; see ../shared/SLURM.md for why each
# setting is there), then:
#   1. runs the sweep locally (`pollen run --quick`, the reference);
#   2. plans it (`pollen plan`), submits it as a job array (submit.sh: the smallest-f wave, then
#      the rest), waits, collects, and checks the CSV equals the local one value for value (all
#      columns but the points' wall time `seconds`) and the sections file byte for byte;
#   3. deletes two results and resubmits with one point made to fail (POLLEN_TEST_FAIL_POINT,
#      test only): Slurm must mark its task FAILED, collect must list it with its error and exit
#      non-zero, and only the deleted points may have run again;
#   4. resubmits without the failure: collect succeeds and still equals the local run.
# Every wait has a timeout; an EXIT trap cancels our jobs and stops every daemon it started by
# its PID file, also on failure, so a second run finds ports 6817/6818 free.
#
# Usage: tests/slurm/run.sh POLLEN_BINARY   (KEEP=1 keeps the scratch directory)
set -euo pipefail

BIN=$(realpath "${1:?usage: $0 POLLEN_BINARY}")
ROOT=$(cd "$(dirname "$0")/../.." && pwd)
SCENE=$ROOT/pipeline/phase_n3.toml
THREADS=2           # rayon threads of the local run and of every task (the values depend on it)
FAIL_POINT=f0.05_g3000

now_ms() { local t=${EPOCHREALTIME/[.,]/}; echo $((t / 1000)); }
# secs_since MS: seconds since the time now_ms gave, with one decimal.
secs_since() { local d=$(( $(now_ms) - $1 )); printf '%d.%d' $((d / 1000)) $((d % 1000 / 100)); }
T0=$(now_ms)
log() { printf '[test-slurm %6s s] %s\n' "$(secs_since "$T0")" "$*"; }
die() { log "FAIL: $*"; exit 1; }
set -E
trap 'log "FAIL: line $LINENO: $BASH_COMMAND exited $?"' ERR

if [ "$(id -u)" != 0 ]; then
    die "needs root (installs packages, runs slurmctld/slurmd/munged as root)"
fi

# --- packages -------------------------------------------------------------------------------
need=0
for c in slurmctld slurmd sbatch squeue sinfo scontrol scancel munged mungekey; do
    command -v "$c" >/dev/null || need=1
done
if [ "$need" = 1 ]; then
    log "installing slurmctld slurmd slurm-client munge"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
        slurmctld slurmd slurm-client munge >/dev/null
fi

WORK=$(mktemp -d /tmp/pollen-slurm.XXXXXX)
chmod 0755 "$WORK"     # munged refuses a socket directory that others cannot traverse
M=$WORK/munge
S=$WORK/slurm
mkdir -p "$M" "$S/state" "$S/spool"
chmod 0755 "$M"
JOBS=()

cleanup() {
    rc=$?
    set +e
    if [ ${#JOBS[@]} -gt 0 ] && [ -s "$S/slurmctld.pid" ]; then
        scancel "${JOBS[@]}" 2>/dev/null
    fi
    # Stop what we started, slurmd first (it talks to slurmctld), by PID file; SIGKILL after 10 s.
    for pidfile in "$S/slurmd.pid" "$S/slurmctld.pid" "$M/munged.pid"; do
        [ -s "$pidfile" ] || continue
        pid=$(cat "$pidfile")
        kill "$pid" 2>/dev/null || continue
        for _ in $(seq 100); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
        if kill -0 "$pid" 2>/dev/null; then kill -9 "$pid" 2>/dev/null; fi
    done
    if [ "$rc" != 0 ]; then
        for f in "$S/slurmctld.log" "$S/slurmd.log" "$M/munged.log" "$WORK"/sweep/logs/*.out; do
            [ -f "$f" ] && { echo "--- tail of $f"; tail -n 20 "$f"; }
        done
        echo "test-slurm: FAILED (exit $rc)"
    fi
    if [ "${KEEP:-0}" = 1 ]; then echo "kept $WORK"; else rm -rf "$WORK"; fi
    exit "$rc"
}
trap cleanup EXIT

# wait_for SECONDS DESCRIPTION COMMAND...: poll COMMAND every 0.2 s until it succeeds.
wait_for() {
    local limit=$1 what=$2
    shift 2
    local end=$(( $(date +%s) + limit ))
    until "$@"; do
        [ "$(date +%s)" -lt "$end" ] || die "timed out after ${limit} s waiting for $what"
        sleep 0.2
    done
}

port_free() { ! (exec 3<>"/dev/tcp/127.0.0.1/$1") 2>/dev/null; }
for port in 6817 6818; do
    port_free "$port" || die "port $port is in use (a Slurm daemon left running?)"
done

# --- munge ----------------------------------------------------------------------------------
mungekey -c -k "$M/munge.key"
munged --socket="$M/munge.socket" --key-file="$M/munge.key" --log-file="$M/munged.log" \
    --pid-file="$M/munged.pid" --seed-file="$M/munged.seed"
wait_for 10 "munged" test -S "$M/munge.socket"

# --- Slurm ----------------------------------------------------------------------------------
NODE=$(slurmd -C | head -n 1)     # NodeName=<host> CPUs=... RealMemory=...
HOST=$(echo "$NODE" | sed -n 's/^NodeName=\([^ ]*\).*/\1/p')
export SLURM_CONF=$S/slurm.conf
cat > "$SLURM_CONF" <<EOF
ClusterName=pollentest
SlurmctldHost=$HOST(127.0.0.1)
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$M/munge.socket
SlurmctldPort=6817
SlurmdPort=6818
StateSaveLocation=$S/state
SlurmdSpoolDir=$S/spool
SlurmctldPidFile=$S/slurmctld.pid
SlurmdPidFile=$S/slurmd.pid
SlurmctldLogFile=$S/slurmctld.log
SlurmdLogFile=$S/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
MpiDefault=none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
SchedulerParameters=batch_sched_delay=0
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
JobCompType=jobcomp/none
MailProg=/bin/true
ReturnToService=2
$NODE NodeAddr=127.0.0.1 State=UNKNOWN
PartitionName=test Nodes=ALL Default=YES MaxTime=INFINITE State=UP
EOF
slurmctld -f "$SLURM_CONF"
slurmd -f "$SLURM_CONF"
node_idle() { [ "$(sinfo -h -o %T 2>/dev/null)" = idle ]; }
wait_for 60 "the node to be idle" node_idle
log "cluster up: $NODE"

# wait_jobs SECONDS JOBID...: until none of the jobs is queued or running.
wait_jobs() {
    local limit=$1
    shift
    local ids
    ids=$(IFS=,; echo "$*")
    jobs_gone() {
        local out
        out=$(squeue -h -j "$ids" -o %i) || die "squeue failed"
        [ -z "$out" ]
    }
    wait_for "$limit" "jobs $ids" jobs_gone
}

# submit: run submit.sh (extra environment from the caller), remember the job ids.
submit() {
    local ids
    ids=$(bash "$SWEEP/submit.sh")
    SUBMITTED=()
    for j in $ids; do SUBMITTED+=("$j"); JOBS+=("$j"); done
}

# The CSV without the `seconds` column (the points' wall time, the one value that may differ).
strip_seconds() {
    awk -F, 'NR == 1 { for (i = 1; i <= NF; i++) if ($i == "seconds") c = i }
             { o = ""; for (i = 1; i <= NF; i++) if (i != c) o = o (o == "" ? "" : ",") $i; print o }' "$1"
}
same_as_local() {
    cmp <(strip_seconds "$LOCAL/phase_n3.csv") <(strip_seconds "$SWEEP/phase_n3.csv") ||
        die "collected CSV differs from the local run"
    cmp "$LOCAL/phase_n3_sections.csv" "$SWEEP/phase_n3_sections.csv" ||
        die "collected sections differ from the local run"
    [ "$(wc -l < "$SWEEP/phase_n3.csv")" = 10 ] || die "expected 9 rows"
}

# --- 1. the local run (reference) ------------------------------------------------------------
LOCAL=$WORK/local
t=$(now_ms)
RAYON_NUM_THREADS=$THREADS timeout 900 "$BIN" --quiet run "$SCENE" --quick --data "$LOCAL"
LOCAL_S=$(secs_since "$t")
log "local run: $LOCAL_S s"

# --- 2. the same plan through Slurm -----------------------------------------------------------
SWEEP=$WORK/sweep
"$BIN" plan "$SCENE" --quick --out "$SWEEP" --chunk 2 --threads "$THREADS" --cpus-per-task 1 \
    --max-running 2 --time 00:15:00 --mem 500M >/dev/null
t=$(now_ms)
submit
wait_jobs 900 "${SUBMITTED[@]}"
SLURM_S=$(secs_since "$t")
log "sweep through Slurm: $SLURM_S s (jobs ${SUBMITTED[*]}, from the first sbatch to an empty queue)"
"$BIN" collect "$SWEEP"
same_as_local
log "check 1 passed: the collected CSV equals the local run (all columns but seconds; sections byte for byte)"

# --- 3. gaps and a failed task ----------------------------------------------------------------
id_of() { awk -F'\t' -v p="$1" '$4 == p { print $3 }' "$SWEEP/tasks.tsv"; }
task_of() { awk -F'\t' -v p="$1" '$4 == p { print $1 }' "$SWEEP/tasks.tsv"; }
GAP=f0.01_g3000         # a seed point, recomputed
rm -r "$SWEEP/results/$(id_of $GAP)" "$SWEEP/results/$(id_of $FAIL_POINT)"
(cd "$SWEEP/results" && sha256sum -- */status.json) > "$WORK/before.sha"
export POLLEN_TEST_FAIL_POINT=$FAIL_POINT
submit
unset POLLEN_TEST_FAIL_POINT
wait_jobs 600 "${SUBMITTED[@]}"
FAIL_JOB=${SUBMITTED[1]}_$(task_of $FAIL_POINT)
scontrol -o show job "$FAIL_JOB" | grep -q 'JobState=FAILED' ||
    die "Slurm does not show task $FAIL_JOB as FAILED: $(scontrol -o show job "$FAIL_JOB")"
if "$BIN" collect "$SWEEP" > "$WORK/collect.out" 2> "$WORK/collect.err"; then
    die "collect exited 0 with a failed point"
fi
cat "$WORK/collect.out" "$WORK/collect.err"
grep -q "^failed  task $(task_of $FAIL_POINT)  $FAIL_POINT  $(id_of $FAIL_POINT): .*deliberate failure" \
    "$WORK/collect.out" || die "collect does not list $FAIL_POINT with its error"
grep -q "1 point(s) failed and 0 missing" "$WORK/collect.err" || die "collect's summary is wrong"
[ -f "$SWEEP/results/$(id_of $GAP)/point.json" ] || die "the gap $GAP was not filled"
# Only the two deleted points ran again: every other status is unchanged.
(cd "$SWEEP/results" && sha256sum -c --quiet "$WORK/before.sha") || die "a finished point was recomputed"
log "checks 2, 3 passed: a failed task is FAILED in Slurm and listed by collect (non-zero exit); only the gaps were recomputed"

# --- 4. the failed point resubmitted -----------------------------------------------------------
submit
wait_jobs 600 "${SUBMITTED[@]}"
"$BIN" collect "$SWEEP"
same_as_local
log "check 4 passed: resubmitted, complete and equal to the local run"
log "quick n = 3 sweep, 9 points: local run $LOCAL_S s, through Slurm $SLURM_S s"
echo "test-slurm: 4 passed, 0 failed"
