#!/usr/bin/env bash
# A one-node SLURM on this machine (a test fixture for `make test-slurm`, like the GL libraries):
# Debian's slurm-wlm and munge, a slurm.conf for this machine's cores and memory, accounting
# (slurmdbd on a local MariaDB without networking, so that `sacct` answers: submitit reads job
# states with it), and the daemons started directly (no systemd needed). Idempotent: run it
# again and it only starts what is not running (and restarts the SLURM daemons if a config
# changed). Ends when `sinfo` shows the node idle. Needs root on Debian (apt-get).
set -euo pipefail

CONF=/etc/slurm/slurm.conf
PARTITION=${SLURM_LOCAL_PARTITION:-debug}
say() { echo "slurm-local: $*"; }
die() { echo "slurm-local: $*" >&2; exit 1; }
running() { [ -f "$1" ] && kill -0 "$(cat "$1")" 2>/dev/null; }

[ "$(id -u)" = 0 ] || die "needs root (it installs Debian packages and starts daemons); run: sudo make slurm-local"
command -v apt-get >/dev/null && command -v dpkg >/dev/null \
  || die "needs a Debian-like system with apt-get (packages slurm-wlm, slurmdbd, munge, mariadb-server); on a real cluster use its own SLURM"

missing=""
for p in slurm-wlm slurmdbd munge mariadb-server; do dpkg -s "$p" >/dev/null 2>&1 || missing="$missing $p"; done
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

mkdir -p /var/lib/slurm/slurmctld /var/lib/slurm/slurmd /var/log/slurm /run/slurm /run/mysqld
chown slurm:slurm /var/lib/slurm/slurmctld /var/log/slurm /run/slurm
chown mysql:mysql /run/mysqld

# MariaDB (its socket only, no network) holding SLURM's accounting database.
if ! mariadb-admin ping >/dev/null 2>&1; then
  say "starting mariadbd (the accounting database; no networking)"
  [ -d /var/lib/mysql/mysql ] || mariadb-install-db --user=mysql >/dev/null
  setsid runuser -u mysql -- /usr/sbin/mariadbd --skip-networking \
    --socket=/run/mysqld/mysqld.sock </dev/null >>/var/log/slurm/mariadbd.log 2>&1 &
  for _ in $(seq 100); do mariadb-admin ping >/dev/null 2>&1 && break; sleep 0.2; done
  mariadb-admin ping >/dev/null 2>&1 || die "mariadbd did not start (see /var/log/slurm/mariadbd.log)"
fi
mariadb -e "CREATE USER IF NOT EXISTS 'slurm'@'localhost' IDENTIFIED BY 'seex-slurm-local';
  GRANT ALL ON slurm_acct_db.* TO 'slurm'@'localhost';"

# install_conf FILE MODE < TEXT: write FILE (owned by slurm) when TEXT differs; remember that.
changed_dbd=0
changed_conf=0
install_conf() {
  local new; new=$(mktemp); cat >"$new"
  if cmp -s "$new" "$1"; then rm -f "$new"; return 1; fi
  say "writing $1"; install -m "$2" -o slurm -g slurm "$new" "$1"; rm -f "$new"
}

install_conf /etc/slurm/slurmdbd.conf 600 <<EOF && changed_dbd=1 || true
# Written by seex's bench/slurm/local.sh (make slurm-local): a one-node test cluster's accounting.
AuthType=auth/munge
DbdHost=localhost
SlurmUser=slurm
PidFile=/run/slurm/slurmdbd.pid
LogFile=/var/log/slurm/slurmdbd.log
StorageType=accounting_storage/mysql
StorageHost=localhost
StorageUser=slurm
StoragePass=seex-slurm-local
StorageLoc=slurm_acct_db
EOF

# slurm.conf: this machine's node line as slurmd measures it (cores, sockets, memory).
host=$(hostname -s)
node=$(slurmd -C | head -n 1 | sed "s/^NodeName=[^ ]*/NodeName=$host/")
install_conf "$CONF" 644 <<EOF && changed_conf=1 || true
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
AccountingStorageType=accounting_storage/slurmdbd
AccountingStorageHost=localhost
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

# restart_or_start NAME CHANGED: the daemon /usr/sbin/NAME, restarted if its config changed.
restart_or_start() {
  local pidfile=/run/slurm/$1.pid
  if running "$pidfile" && [ "$2" = 1 ]; then
    say "restarting $1 (its config changed)"
    kill "$(cat "$pidfile")"
    for _ in $(seq 50); do running "$pidfile" || break; sleep 0.2; done
  fi
  if ! running "$pidfile"; then say "starting $1"; "/usr/sbin/$1"; fi
}

restart_or_start slurmdbd "$changed_dbd"
for _ in $(seq 100); do sacctmgr -n list cluster >/dev/null 2>&1 && break; sleep 0.2; done
sacctmgr -n list cluster >/dev/null 2>&1 || die "slurmdbd does not answer (see /var/log/slurm/slurmdbd.log)"
restart_or_start slurmctld "$(( changed_conf | changed_dbd ))"
restart_or_start slurmd "$changed_conf"

for _ in $(seq 60); do
  state=$(sinfo -h -n "$host" -o %t 2>/dev/null || true)
  case "$state" in
    idle|mix|alloc)
      sacct -n -X -S now >/dev/null 2>&1 || { sleep 1; continue; }
      say "node $host $state in partition $PARTITION ($(sinfo -h -o '%c CPUs, %m MB' -n "$host")), accounting up"
      exit 0 ;;
    down*|drain*) scontrol update nodename="$host" state=resume 2>/dev/null || true ;;
  esac
  sleep 1
done
die "the node did not come up (state '${state:-none}', or sacct does not answer); see /var/log/slurm/"
