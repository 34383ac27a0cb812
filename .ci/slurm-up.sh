#!/usr/bin/env bash
# A one-node SLURM cluster with accounting, from Debian's packages, started by hand as root
# (CI machines have no systemd): munged, mariadb, slurmdbd, slurmctld, slurmd. The study test
# runs `headmon study run --executor slurm` against it; the SLURM executor plugin reads job
# states with sacct, which needs slurmdbd and its database.
#
# Idempotent: packages are installed only when missing, the configuration is rewritten each
# time (same content), and a daemon that already answers is left running.
# Usage: bash .ci/slurm-up.sh   (exit 0 with the cluster up, else non-zero with the reason)
set -euo pipefail
export DEBIAN_FRONTEND=noninteractive
say() { echo "slurm-up: $*"; }

if [ "$(id -u)" != 0 ]; then say "needs root"; exit 1; fi

pkgs=()
for p in slurm-wlm slurmdbd munge mariadb-server; do
  dpkg -s "$p" >/dev/null 2>&1 || pkgs+=("$p")
done
if [ ${#pkgs[@]} -gt 0 ]; then
  say "installing ${pkgs[*]}"
  apt-get update -qq
  apt-get install -y -qq --no-install-recommends "${pkgs[@]}" >/dev/null
fi

host=$(hostname -s)
cpus=$(nproc)
# leave 2 GiB to the system; jobs ask for memory (--mem) and must fit the node's RealMemory
mem_mb=$(( $(awk '/MemTotal/ {print int($2 / 1024)}' /proc/meminfo) - 2048 ))
[ "$mem_mb" -gt 1024 ] || mem_mb=1024
dbpass=headmon-ci

wait_for() {  # wait_for SECONDS DESCRIPTION COMMAND...
  local n=$1 what=$2; shift 2
  for _ in $(seq 1 "$n"); do "$@" >/dev/null 2>&1 && return 0; sleep 1; done
  say "$what did not come up within ${n}s"; return 1
}

# --- munge: the credentials every SLURM daemon and client checks
mkdir -p /run/munge /var/log/munge /var/lib/munge
chown munge:munge /run/munge /var/log/munge /var/lib/munge
chmod 0755 /run/munge
if [ ! -s /etc/munge/munge.key ]; then
  dd if=/dev/urandom bs=1 count=1024 of=/etc/munge/munge.key 2>/dev/null
fi
chown munge:munge /etc/munge/munge.key; chmod 0400 /etc/munge/munge.key
if ! munge -n 2>/dev/null | unmunge >/dev/null 2>&1; then
  say "starting munged"
  runuser -u munge -- /usr/sbin/munged --force
  wait_for 20 munged sh -c 'munge -n | unmunge'
fi

# --- MariaDB: the accounting database behind slurmdbd
mkdir -p /run/mysqld; chown mysql:mysql /run/mysqld
if ! mysqladmin ping >/dev/null 2>&1; then
  say "starting mariadb"
  [ -d /var/lib/mysql/mysql ] || mariadb-install-db --user=mysql --datadir=/var/lib/mysql >/dev/null
  (setsid /usr/sbin/mariadbd --user=mysql --datadir=/var/lib/mysql --socket=/run/mysqld/mysqld.sock \
     --pid-file=/run/mysqld/mysqld.pid >/var/log/mysql-headmon-ci.log 2>&1 &)
  wait_for 60 mariadb mysqladmin ping
fi
mysql -e "CREATE DATABASE IF NOT EXISTS slurm_acct_db;
          CREATE USER IF NOT EXISTS 'slurm'@'localhost' IDENTIFIED BY '$dbpass';
          GRANT ALL ON slurm_acct_db.* TO 'slurm'@'localhost'; FLUSH PRIVILEGES;"

# --- configuration
mkdir -p /etc/slurm /var/lib/slurm/slurmctld /var/lib/slurm/slurmd /var/log/slurm /run/slurm
cat >/etc/slurm/slurmdbd.conf <<EOF
AuthType=auth/munge
DbdHost=localhost
SlurmUser=root
StorageType=accounting_storage/mysql
StorageHost=localhost
StorageUser=slurm
StoragePass=$dbpass
StorageLoc=slurm_acct_db
LogFile=/var/log/slurm/slurmdbd.log
PidFile=/run/slurm/slurmdbd.pid
EOF
chmod 0600 /etc/slurm/slurmdbd.conf

cat >/etc/slurm/slurm.conf <<EOF
ClusterName=headmon-ci
SlurmctldHost=$host
SlurmUser=root
AuthType=auth/munge
MpiDefault=none
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
ReturnToService=2
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core_Memory
StateSaveLocation=/var/lib/slurm/slurmctld
SlurmdSpoolDir=/var/lib/slurm/slurmd
SlurmctldPidFile=/run/slurm/slurmctld.pid
SlurmdPidFile=/run/slurm/slurmd.pid
SlurmctldLogFile=/var/log/slurm/slurmctld.log
SlurmdLogFile=/var/log/slurm/slurmd.log
AccountingStorageType=accounting_storage/slurmdbd
AccountingStorageHost=localhost
JobAcctGatherType=jobacct_gather/none
JobCompType=jobcomp/none
# small test jobs: react fast
MinJobAge=60
SchedulerParameters=batch_sched_delay=0
NodeName=$host CPUs=$cpus RealMemory=$mem_mb State=UNKNOWN
PartitionName=main Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF

# --- slurmdbd, then the controller (which registers the cluster with it), then the node
if ! sacctmgr -n list cluster >/dev/null 2>&1; then
  say "starting slurmdbd"
  /usr/sbin/slurmdbd
  wait_for 30 slurmdbd sacctmgr -n list cluster
fi
if ! sacctmgr -n list cluster format=cluster | grep -qw headmon-ci; then
  sacctmgr -i add cluster headmon-ci >/dev/null
fi
if ! scontrol ping 2>/dev/null | grep -q UP; then
  say "starting slurmctld"
  /usr/sbin/slurmctld
  wait_for 30 slurmctld sh -c 'scontrol ping | grep -q UP'
fi
if ! sinfo -h -N -o '%T' 2>/dev/null | grep -Eq '^(idle|mixed|allocated|completing)'; then
  say "starting slurmd"
  pgrep -x slurmd >/dev/null || /usr/sbin/slurmd
  scontrol update nodename="$host" state=resume >/dev/null 2>&1 || true
  wait_for 30 slurmd sh -c "sinfo -h -N -o '%T' | grep -Eq '^(idle|mixed|allocated)'"
fi
# an account for root, so that jobs are accounted like a user's on a site
sacctmgr -n list account format=account | grep -qw headmon || sacctmgr -i add account headmon >/dev/null
sacctmgr -n list user format=user,defaultaccount | grep -q '^ *root' || \
  sacctmgr -i add user root account=headmon >/dev/null
say "cluster up: $(sinfo -h -o '%P %D nodes %c cpus %m MB %T' | head -1)"
