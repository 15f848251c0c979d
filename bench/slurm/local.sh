#!/usr/bin/env bash
# A one-node SLURM on this machine (a test fixture for `make test-slurm`, like the GL libraries):
# Debian's slurm-wlm and munge, a slurm.conf for this machine's cores and memory, and the
# munge, controller and node daemons started directly (no systemd needed). Idempotent: run it
# again and it only starts what is not running (and restarts the daemons if slurm.conf changed).
# Ends when `sinfo` shows the node idle. Needs root on Debian (apt-get).
set -euo pipefail

CONF=/etc/slurm/slurm.conf
PARTITION=${SLURM_LOCAL_PARTITION:-debug}
say() { echo "slurm-local: $*"; }
die() { echo "slurm-local: $*" >&2; exit 1; }

[ "$(id -u)" = 0 ] || die "needs root (it installs Debian packages and starts daemons); run: sudo make slurm-local"
command -v apt-get >/dev/null && command -v dpkg >/dev/null \
  || die "needs a Debian-like system with apt-get (packages slurm-wlm and munge); on a real cluster use its own SLURM"

missing=""
for p in slurm-wlm munge; do dpkg -s "$p" >/dev/null 2>&1 || missing="$missing $p"; done
if [ -n "$missing" ]; then
  say "installing$missing"
  apt-get update -qq
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $missing >/dev/null
fi

# munge: a key and the daemon (as the munge user).
if [ ! -s /etc/munge/munge.key ]; then
  say "creating /etc/munge/munge.key"
  if command -v mungekey >/dev/null; then mungekey --create --keyfile=/etc/munge/munge.key; else
    dd if=/dev/urandom bs=1 count=1024 of=/etc/munge/munge.key status=none; fi
  chown munge:munge /etc/munge/munge.key && chmod 400 /etc/munge/munge.key
fi
mkdir -p /run/munge /var/log/munge /var/lib/munge
chown munge:munge /run/munge /var/log/munge /var/lib/munge
if ! munge -n </dev/null 2>/dev/null | unmunge >/dev/null 2>&1; then
  say "starting munged"
  runuser -u munge -- /usr/sbin/munged --force
  for _ in $(seq 50); do munge -n </dev/null 2>/dev/null | unmunge >/dev/null 2>&1 && break; sleep 0.2; done
  munge -n </dev/null | unmunge >/dev/null || die "munged did not start (see /var/log/munge/munged.log)"
fi

# slurm.conf: this machine's node line as slurmd measures it (cores, sockets, memory).
host=$(hostname -s)
node=$(slurmd -C | head -n 1 | sed "s/^NodeName=[^ ]*/NodeName=$host/")
mkdir -p /var/lib/slurm/slurmctld /var/lib/slurm/slurmd /var/log/slurm /run/slurm
chown slurm:slurm /var/lib/slurm/slurmctld /var/log/slurm
new=$(mktemp)
cat >"$new" <<EOF
# Written by seex's bench/slurm/local.sh (make slurm-local): a one-node test cluster.
ClusterName=seex-local
SlurmctldHost=$host
SlurmUser=slurm
SlurmdUser=root
AuthType=auth/munge
StateSaveLocation=/var/lib/slurm/slurmctld
SlurmdSpoolDir=/var/lib/slurm/slurmd
SlurmctldPidFile=/run/slurm/slurmctld.pid
SlurmdPidFile=/run/slurm/slurmd.pid
SlurmctldLogFile=/var/log/slurm/slurmctld.log
SlurmdLogFile=/var/log/slurm/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
JobRequeue=1
KillWait=30
MinJobAge=3600
MpiDefault=none
$node State=UNKNOWN
PartitionName=$PARTITION Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF
changed=0
if ! cmp -s "$new" "$CONF"; then
  say "writing $CONF ($node)"
  install -m 644 "$new" "$CONF"
  changed=1
fi
rm -f "$new"

running() { [ -f "$1" ] && kill -0 "$(cat "$1")" 2>/dev/null; }
for daemon in slurmctld slurmd; do
  pidfile=/run/slurm/$daemon.pid
  if running "$pidfile" && [ "$changed" = 1 ]; then
    say "restarting $daemon (slurm.conf changed)"
    kill "$(cat "$pidfile")"
    for _ in $(seq 50); do running "$pidfile" || break; sleep 0.2; done
  fi
  if ! running "$pidfile"; then
    say "starting $daemon"
    "/usr/sbin/$daemon"
  fi
done

for _ in $(seq 60); do
  state=$(sinfo -h -n "$host" -o %t 2>/dev/null || true)
  case "$state" in
    idle|mix|alloc) say "node $host $state in partition $PARTITION ($(sinfo -h -o '%c CPUs, %m MB' -n "$host"))"; exit 0 ;;
    down*|drain*) scontrol update nodename="$host" state=resume 2>/dev/null || true ;;
  esac
  sleep 1
done
die "the node did not come up (state '${state:-none}'); see /var/log/slurm/slurmctld.log and slurmd.log"
