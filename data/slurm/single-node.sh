#!/usr/bin/env bash
# A one-node Slurm cluster on this machine, for the tests of the Slurm backends (issue 18):
# installs Debian's slurmctld, slurmd, slurm-client and munge when missing, writes a minimal
# slurm.conf (this host, its CPUs and memory; no accounting) and starts munged, slurmctld and
# slurmd. Idempotent: a cluster already answering `sinfo` is left alone.
#
#   data/slurm/single-node.sh        # start (root, or sudo)
#   data/slurm/single-node.sh stop   # stop the daemons
#
# Exit code 0 when `sinfo` shows the node idle at the end, 1 otherwise (with the reason).
set -uo pipefail
SUDO=""; [ "$(id -u)" = 0 ] || SUDO="sudo"

say() { echo "slurm: $*" >&2; }

if [ "${1:-}" = stop ]; then
  $SUDO pkill -x slurmd; $SUDO pkill -x slurmctld; $SUDO pkill -x munged
  exit 0
fi

if command -v sinfo >/dev/null && timeout 5 sinfo -h -o %t 2>/dev/null | grep -qE '^(idle|mix|alloc)'; then
  exit 0
fi

if ! command -v slurmctld >/dev/null || ! command -v slurmd >/dev/null || ! command -v sbatch >/dev/null \
   || ! command -v munged >/dev/null; then
  if ! command -v apt-get >/dev/null; then say "no apt-get to install Slurm"; exit 1; fi
  say "installing slurmctld slurmd slurm-client munge"
  $SUDO apt-get update -qq >/dev/null 2>&1
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq slurmctld slurmd slurm-client munge >/dev/null 2>&1 \
    || { say "apt-get install slurmctld slurmd slurm-client munge failed"; exit 1; }
fi

host=$(hostname -s)
cpus=$(nproc)
mem_mb=$(awk '/MemTotal/ { printf "%d", $2 / 1024 * 0.9 }' /proc/meminfo)
conf=/etc/slurm/slurm.conf
$SUDO mkdir -p /etc/slurm /var/spool/slurmctld /var/spool/slurmd /var/log/slurm /run/munge /var/lib/munge /var/log/munge /etc/munge
$SUDO tee "$conf" >/dev/null <<EOF
# Written by bemdem's data/slurm/single-node.sh: one node, for tests.
ClusterName=bemdem
SlurmctldHost=$host
SlurmUser=root
AuthType=auth/munge
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
# FIFO, rescheduled every second: tests submit many short tasks.
SchedulerType=sched/builtin
SchedulerParameters=sched_interval=1,batch_sched_delay=0
SlurmctldPidFile=/run/slurmctld.pid
SlurmdPidFile=/run/slurmd.pid
StateSaveLocation=/var/spool/slurmctld
SlurmdSpoolDir=/var/spool/slurmd
SlurmctldLogFile=/var/log/slurm/slurmctld.log
SlurmdLogFile=/var/log/slurm/slurmd.log
ReturnToService=2
MinJobAge=600
MaxArraySize=100001
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
NodeName=$host CPUs=$cpus RealMemory=$mem_mb State=UNKNOWN
PartitionName=main Nodes=$host Default=YES MaxTime=INFINITE State=UP OverSubscribe=NO
EOF
# No cgroup.conf: with proctrack/linuxproc and task/none slurmd needs none (22.05 refuses
# CgroupPlugin=disabled).

if [ ! -s /etc/munge/munge.key ]; then
  $SUDO dd if=/dev/urandom of=/etc/munge/munge.key bs=1024 count=1 status=none
fi
if id munge >/dev/null 2>&1; then
  $SUDO chown -R munge:munge /etc/munge /run/munge /var/lib/munge /var/log/munge
  $SUDO chmod 0700 /etc/munge /var/lib/munge /var/log/munge
  $SUDO chmod 0400 /etc/munge/munge.key
  $SUDO chmod 0755 /run/munge
fi
if ! pgrep -x munged >/dev/null; then
  if id munge >/dev/null 2>&1; then
    if [ -z "$SUDO" ]; then runuser -u munge -- /usr/sbin/munged || su -s /bin/sh munge -c /usr/sbin/munged
    else sudo -u munge /usr/sbin/munged; fi || { say "munged did not start"; exit 1; }
  else
    $SUDO /usr/sbin/munged --force || { say "munged did not start"; exit 1; }
  fi
fi
pgrep -x slurmctld >/dev/null || $SUDO /usr/sbin/slurmctld || { say "slurmctld did not start (see /var/log/slurm/slurmctld.log)"; exit 1; }
pgrep -x slurmd >/dev/null || $SUDO /usr/sbin/slurmd || { say "slurmd did not start (see /var/log/slurm/slurmd.log)"; exit 1; }

for _ in $(seq 1 30); do
  state=$(timeout 5 sinfo -h -o %t 2>/dev/null | head -1)
  case "$state" in
    idle|mix|alloc) exit 0 ;;
    down*|drain*) $SUDO scontrol update nodename="$host" state=resume >/dev/null 2>&1 ;;
  esac
  sleep 1
done
say "the node is not idle after 30 s (sinfo: ${state:-no answer}); see /var/log/slurm/"
exit 1
