#!/bin/bash
# Starts a one-node Slurm cluster on this machine (munge, slurmctld, slurmd; one node with
# this machine's CPUs and four times its memory, one partition `debug`), installing
# Debian's slurm-wlm and munge first when they are absent. The node claims more memory
# than the machine has (`SlurmdParameters=config_overrides`) so that the tests can tell a
# job checked against the cluster's nodes from one checked against this machine; no test
# runs a job that big. Idempotent: with the cluster up and its configuration current it
# only checks it.
# Needs root (CI and the test machines run as root). Used by .ci/run and by the Slurm
# tests (tests/slurm_e2e.rs).
set -euo pipefail

log() { echo "start-cluster: $*" >&2; }

host=$(hostname -s)
cpus=$(nproc)
mem=$(( $(awk '/MemTotal/ {print int($2 / 1024)}' /proc/meminfo) * 4 ))
conf=$(cat <<CONF
ClusterName=jellybatch-test
SlurmctldHost=$host
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
StateSaveLocation=/var/spool/slurmctld
SlurmdSpoolDir=/var/spool/slurmd
SlurmctldPidFile=/run/slurmctld.pid
SlurmdPidFile=/run/slurmd.pid
SlurmctldLogFile=/var/log/slurm/slurmctld.log
SlurmdLogFile=/var/log/slurm/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SwitchType=switch/none
MpiDefault=none
ReturnToService=2
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
# The node's size as configured, not as measured (its memory is four times the machine's).
SlurmdParameters=config_overrides
# A finished job stays visible to scontrol for MinJobAge seconds.
MinJobAge=300
KillWait=30
InactiveLimit=0
SlurmctldTimeout=30
SlurmdTimeout=60
NodeName=$host CPUs=$cpus RealMemory=$mem State=UNKNOWN
PartitionName=debug Nodes=$host Default=YES MaxTime=INFINITE State=UP
CONF
)
if [ "$(cat /etc/slurm/slurm.conf 2>/dev/null)" = "$conf" ] \
    && sinfo -h -o %T 2>/dev/null | grep -qE '^(idle|mixed|allocated)'; then
    log "cluster already up: $(sinfo -h -o '%P %D %T %C %m')"
    exit 0
fi
if [ "$(id -u)" != 0 ]; then
    log "needs root to install and start Slurm"
    exit 1
fi
if ! command -v slurmctld >/dev/null || ! command -v munged >/dev/null; then
    log "installing slurm-wlm and munge"
    export DEBIAN_FRONTEND=noninteractive
    apt-get install -y --no-install-recommends slurm-wlm munge >/dev/null 2>&1 || {
        apt-get update -qq >/dev/null
        apt-get install -y --no-install-recommends slurm-wlm munge >/dev/null
    }
fi

mkdir -p /etc/slurm /var/spool/slurmctld /var/spool/slurmd /var/log/slurm /run/munge
printf '%s\n' "$conf" > /etc/slurm/slurm.conf
chown munge:munge /run/munge
if ! pgrep -x munged >/dev/null; then
    log "starting munged"
    su -s /bin/sh munge -c "/usr/sbin/munged" || /usr/sbin/munged --force
fi
pkill -x slurmctld 2>/dev/null || true
pkill -x slurmd 2>/dev/null || true
sleep 1
log "starting slurmctld and slurmd ($host: $cpus CPUs, $mem MB configured)"
/usr/sbin/slurmctld -c
/usr/sbin/slurmd
for _ in $(seq 1 60); do
    state=$(sinfo -h -o %T 2>/dev/null | head -n 1 || true)
    case "$state" in
        idle|mixed|allocated)
            log "cluster up: $(sinfo -h -o '%P %D %T %C')"
            exit 0
            ;;
        down*|drain*)
            scontrol update nodename="$host" state=resume 2>/dev/null || true
            ;;
    esac
    sleep 1
done
log "the node did not come up; slurmctld log:"
tail -n 20 /var/log/slurm/slurmctld.log >&2 || true
tail -n 20 /var/log/slurm/slurmd.log >&2 || true
exit 1
