#!/bin/bash
# A one-node Slurm cluster on this machine, to try deploy/slurm/ before a real one: MUNGE,
# slurmctld and slurmd with a generated slurm.conf, everything (keys, state, logs, pids) in one
# folder, the daemons started and stopped by their PIDs; nothing of the system's Slurm or MUNGE
# configuration is used or changed.
#   deploy/slurm/local-cluster.sh start DIR     # prints the SLURM_CONF line to export
#   deploy/slurm/local-cluster.sh status DIR
#   deploy/slurm/local-cluster.sh stop DIR      # cancels its jobs, stops the daemons
# Needs Debian's slurm-wlm and munge, and root (slurmd starts jobs as their users). The node
# has this machine's CPUs and one partition, `local`, which is not a default: submit with
# --partition=local, as a site that needs a partition would have you do.
set -euo pipefail

usage() { echo "usage: $0 start|status|stop DIR" >&2; exit 2; }
[[ $# -eq 2 ]] || usage
action=$1
dir=$2
export PATH="$PATH:/usr/sbin:/sbin"

# A TCP port nothing listens on, below the kernel's range for outgoing connections (a port in
# that range may be taken by a client socket at any moment).
free_port() {
  local low port
  low=$(cut -f1 /proc/sys/net/ipv4/ip_local_port_range 2>/dev/null || echo 32768)
  for _ in $(seq 100); do
    port=$((10000 + RANDOM % (low - 10000)))
    if ! (exec 3<>"/dev/tcp/127.0.0.1/$port") 2>/dev/null; then
      echo "$port"
      return
    fi
  done
  echo "$0: no free port found" >&2
  exit 1
}

# Starts a daemon in its own process group, its output in DIR/NAME.out, its PID in DIR/pids.
spawn() {
  local name=$1
  shift
  setsid "$@" >"$dir/$name.out" 2>&1 </dev/null &
  echo "$name $!" >>"$dir/pids"
}

# wait_for SECONDS WHAT CHECK...: until CHECK succeeds, by the clock (a check may itself take
# seconds), failing at once when a daemon has died.
wait_for() {
  local seconds=$1 what=$2
  shift 2
  local deadline=$(($(date +%s) + seconds))
  while (($(date +%s) < deadline)); do
    if "$@"; then return 0; fi
    local name pid
    while read -r name pid; do
      if ! kill -0 "$pid" 2>/dev/null; then
        echo "$0: $name exited while waiting for $what; its log ends:" >&2
        tail -n 5 "$dir/$name.out" >&2
        return 1
      fi
    done <"$dir/pids"
    sleep 0.2
  done
  echo "$0: timed out after $seconds s waiting for $what (logs in $dir)" >&2
  return 1
}

idle() { [[ $(SLURM_CONF="$dir/slurm.conf" timeout 5 sinfo -h -o %t 2>/dev/null) == idle ]]; }

start() {
  for tool in munged slurmctld slurmd sbatch sinfo; do
    command -v "$tool" >/dev/null || { echo "$0: no $tool (apt-get install slurm-wlm munge)" >&2; exit 2; }
  done
  [[ $(id -u) -eq 0 ]] || { echo "$0: slurmd needs root" >&2; exit 2; }
  if [[ -e $dir/pids ]]; then
    echo "$0: $dir already holds a cluster ($0 stop $dir first)" >&2
    exit 2
  fi
  mkdir -p "$dir/state" "$dir/spool"
  dir=$(cd "$dir" && pwd)
  : >"$dir/pids"
  # A start that fails leaves nothing running.
  trap 'stop_daemons; rm -f "$dir/pids"' EXIT
  head -c 1024 /dev/urandom >"$dir/munge.key"
  chmod 0400 "$dir/munge.key"
  spawn munged munged --foreground --force --key-file="$dir/munge.key" --socket="$dir/munge.socket" \
    --pid-file="$dir/munged.pid" --log-file="$dir/munged.log" --seed-file="$dir/munged.seed"
  wait_for 10 "munged's socket" test -S "$dir/munge.socket"
  for _ in 1 2 3; do
    write_conf
    spawn slurmctld slurmctld -D -f "$dir/slurm.conf"
    spawn slurmd slurmd -D -f "$dir/slurm.conf"
    if wait_for 60 "the node to be idle" idle; then
      trap - EXIT
      echo "export SLURM_CONF=$dir/slurm.conf"
      return
    fi
    # A port taken between the check and the bind: stop the two and try new ports.
    stop_daemons slurmctld slurmd
  done
  echo "$0: the cluster did not come up (logs in $dir)" >&2
  exit 1
}

# slurm.conf for this machine's one node, on two free ports.
write_conf() {
  local host cpus
  host=$(hostname -s)
  cpus=$(nproc)
  # Addresses given, so the cluster needs no name resolution of this host.
  cat >"$dir/slurm.conf" <<CONF
ClusterName=psonnlocal
SlurmctldHost=$host(127.0.0.1)
SlurmctldPort=$(free_port)
SlurmdPort=$(free_port)
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket=$dir/munge.socket
CredType=cred/munge
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool
SlurmctldPidFile=$dir/slurmctld.pid
SlurmdPidFile=$dir/slurmd.pid
SlurmctldLogFile=$dir/slurmctld.log
SlurmdLogFile=$dir/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
SchedulerType=sched/backfill
ReturnToService=2
MpiDefault=none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
NodeName=$host NodeAddr=127.0.0.1 CPUs=$cpus State=UNKNOWN
PartitionName=local Nodes=$host Default=NO MaxTime=INFINITE State=UP
CONF
}

# Kills the named daemons (every one without names), each with its process group and the
# helpers that left it, last started first, and drops them from DIR/pids.
stop_daemons() {
  local name pid keep=()
  while read -r name pid; do
    if (($# == 0)) || [[ " $* " == *" $name "* ]]; then
      pkill -KILL -P "$pid" 2>/dev/null || true
      kill -KILL -- "-$pid" 2>/dev/null || kill -KILL "$pid" 2>/dev/null || true
      for _ in $(seq 50); do
        kill -0 -- "-$pid" 2>/dev/null || break
        sleep 0.1
      done
    else
      keep+=("$name $pid")
    fi
  done < <(tac "$dir/pids")
  if ((${#keep[@]} > 0)); then printf '%s\n' "${keep[@]}" | tac >"$dir/pids"; else : >"$dir/pids"; fi
}

status() {
  [[ -e $dir/pids ]] || { echo "no cluster in $dir"; exit 1; }
  local name pid down=0
  while read -r name pid; do
    if kill -0 "$pid" 2>/dev/null; then echo "$name: running (pid $pid)"; else echo "$name: stopped"; down=1; fi
  done <"$dir/pids"
  SLURM_CONF="$dir/slurm.conf" sinfo || down=1
  SLURM_CONF="$dir/slurm.conf" squeue || true
  return $down
}

stop() {
  [[ -e $dir/pids ]] || { echo "no cluster in $dir"; exit 0; }
  SLURM_CONF="$dir/slurm.conf" timeout 10 scancel --partition=local 2>/dev/null || true
  for _ in $(seq 50); do
    [[ -z $(SLURM_CONF="$dir/slurm.conf" timeout 5 squeue -h 2>/dev/null) ]] && break
    sleep 0.2
  done
  stop_daemons
  rm -f "$dir/pids"
  echo "stopped the cluster in $dir"
}

case $action in
  start) start ;;
  status) status ;;
  stop) stop ;;
  *) usage ;;
esac
