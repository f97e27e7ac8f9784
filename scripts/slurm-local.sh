#!/usr/bin/env bash
# A one-node SLURM on this machine, for trying and testing hydra/launcher=slurm for real.
#
#   scripts/slurm-local.sh install   apt-get the Debian packages (slurmctld slurmd slurm-client munge); root
#   scripts/slurm-local.sh up        write slurm.conf into the scratch folder, start munged (unless one runs),
#                                    slurmctld -D and slurmd -D in the background; wait until the node is idle
#   scripts/slurm-local.sh down      stop what `up` started, by the pids it recorded (TERM, then KILL after 10 s)
#   scripts/slurm-local.sh status    the recorded daemons and `sinfo`; exit 0 only if the node answers
#   scripts/slurm-local.sh env       print `export SLURM_CONF=...` (eval it before sbatch/squeue/submitit)
#   scripts/slurm-local.sh conf      print the slurm.conf `up` writes (nothing is started or written)
#
# No systemd needed. Config, state, spool, logs and pid files live in $NHMR_SLURM_DIR (default
# /tmp/nhmr-slurm). No accounting (no slurmdbd): `sacct` fails, so a job killed before it writes its
# result makes a submitit sweep wait; put a `timeout` around sweeps (docs/clusters.md).
# Every wait is bounded; an error is one line `slurm-local: <command>: <first error line>` and exit 1.
set -euo pipefail

DIR=${NHMR_SLURM_DIR:-/tmp/nhmr-slurm}
CONF=$DIR/slurm.conf
PARTITION=${NHMR_SLURM_PARTITION:-debug}
UP_TIMEOUT=${NHMR_SLURM_UP_TIMEOUT:-30}   # [s] until sinfo reports the node idle
PKGS=(slurmctld slurmd slurm-client munge)

die() { echo "slurm-local: $*" >&2; exit 1; }
first_line() { grep -m1 -v '^\s*$' "$1" 2>/dev/null || echo "(no output)"; }
have_all() { command -v slurmctld >/dev/null && command -v slurmd >/dev/null && command -v sinfo >/dev/null && command -v munged >/dev/null; }
running() { kill -0 "$1" 2>/dev/null && [[ $(awk '{print $3}' "/proc/$1/stat" 2>/dev/null) != Z ]]; }  # a zombie has ended
alive() { [[ -f $DIR/$1.pid ]] && running "$(cat "$DIR/$1.pid")"; }

do_install() {
  if have_all; then echo "slurm-local: packages already installed"; return 0; fi
  [[ $(id -u) -eq 0 ]] || die "install: needs root (apt-get install ${PKGS[*]})"
  mkdir -p "$DIR"
  export DEBIAN_FRONTEND=noninteractive
  timeout 300 apt-get update -qq >"$DIR/apt.log" 2>&1 || die "apt-get update: $(first_line "$DIR/apt.log")"
  timeout 600 apt-get install -y -qq --no-install-recommends "${PKGS[@]}" >>"$DIR/apt.log" 2>&1 \
    || die "apt-get install ${PKGS[*]}: $(grep -m1 -E '^(E:|W:)' "$DIR/apt.log" || first_line "$DIR/apt.log")"
  have_all || die "install: slurmctld/slurmd/sinfo/munged still not on PATH after apt-get install"
  echo "slurm-local: installed ${PKGS[*]}"
}

write_conf() {
  local host cpus mem_mb
  host=$(hostname -s)
  getent hosts "$host" >/dev/null || die "up: hostname -s ($host) does not resolve (add it to /etc/hosts)"
  cpus=$(nproc)
  mem_mb=$(awk '/MemTotal/ {print int($2 / 1024 * 0.9)}' /proc/meminfo)   # a little under the machine's
  cat <<EOF
# written by scripts/slurm-local.sh: one node, no cgroups, no accounting
ClusterName=nhmr-local
SlurmctldHost=$host
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
StateSaveLocation=$DIR/state
SlurmdSpoolDir=$DIR/spool
SlurmctldPidFile=$DIR/slurmctld.daemon.pid
SlurmdPidFile=$DIR/slurmd.daemon.pid
SlurmctldLogFile=$DIR/log/slurmctld.log
SlurmdLogFile=$DIR/log/slurmd.log
SlurmctldPort=${NHMR_SLURMCTLD_PORT:-6817}
SlurmdPort=${NHMR_SLURMD_PORT:-6818}
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU_Memory
DefMemPerCPU=1024
MailProg=/bin/true
ReturnToService=2
SlurmdTimeout=60
MinJobAge=600
NodeName=$host CPUs=$cpus RealMemory=$mem_mb State=UNKNOWN
PartitionName=$PARTITION Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF
}

daemon_error() {  # the fatal line of a daemon's log, else its last error line, else its first line
  local f=$DIR/log/$1.out
  grep -m1 'fatal' "$f" 2>/dev/null || grep 'error' "$f" 2>/dev/null | tail -1 || first_line "$f"
}

start_bg() {  # name command...: start in the background, stdio to files (never to the caller's pipes)
  local name=$1; shift
  "$@" </dev/null >"$DIR/log/$name.out" 2>&1 &
  echo $! >"$DIR/$name.pid"
}

up() {
  have_all || die "up: slurmctld/slurmd/sinfo/munged not installed (run: $0 install)"
  [[ $(id -u) -eq 0 ]] || die "up: needs root (slurmd runs jobs as their users)"
  if alive slurmctld && alive slurmd; then echo "slurm-local: already up ($CONF)"; wait_idle; return 0; fi
  mkdir -p "$DIR/state" "$DIR/spool" "$DIR/log"
  write_conf >"$CONF"
  export SLURM_CONF=$CONF
  # munge: reuse a running munged (e.g. the machine's own), else start ours as the munge user
  if ! munge -n </dev/null 2>/dev/null | unmunge >/dev/null 2>&1; then
    [[ -f /etc/munge/munge.key ]] || die "up: /etc/munge/munge.key missing (reinstall munge, or run mungekey as the munge user)"
    install -d -o munge -g munge -m 0755 /run/munge
    start_bg munged setpriv --reuid=munge --regid=munge --init-groups munged --foreground
    local i
    for i in $(seq 50); do munge -n </dev/null 2>/dev/null | unmunge >/dev/null 2>&1 && break; sleep 0.1; done
    munge -n </dev/null 2>/dev/null | unmunge >/dev/null 2>&1 || die "munged: $(first_line "$DIR/log/munged.out")"
  fi
  local port
  for port in "${NHMR_SLURMCTLD_PORT:-6817}" "${NHMR_SLURMD_PORT:-6818}"; do
    ! (exec 3<>"/dev/tcp/127.0.0.1/$port") 2>/dev/null \
      || die "up: port $port already in use (another SLURM? set NHMR_SLURMCTLD_PORT / NHMR_SLURMD_PORT)"
  done
  alive slurmctld || start_bg slurmctld slurmctld -D -f "$CONF"
  alive slurmd || start_bg slurmd slurmd -D -f "$CONF"
  wait_idle
  echo "slurm-local: up, partition $PARTITION on $(hostname -s); export SLURM_CONF=$CONF"
}

wait_idle() {
  export SLURM_CONF=$CONF
  local deadline=$((SECONDS + UP_TIMEOUT)) state=""
  while ((SECONDS < deadline)); do
    for d in slurmctld slurmd; do
      alive "$d" || die "$d -D exited: $(daemon_error "$d")"
    done
    state=$(timeout 5 sinfo -h -o %T 2>/dev/null | head -1 || true)
    case $state in idle|mixed|allocated|completing) return 0 ;; esac
    sleep 0.5
  done
  die "up: node not idle after ${UP_TIMEOUT} s (sinfo: ${state:-no answer}; logs in $DIR/log)"
}

down() {  # TERM the recorded pids together (munged only if `up` started it), KILL what is left after 10 s
  local name pid pids=() names=()
  for name in slurmd slurmctld munged; do
    [[ -f $DIR/$name.pid ]] || continue
    pid=$(cat "$DIR/$name.pid")
    rm -f "$DIR/$name.pid"
    running "$pid" || continue
    kill -TERM "$pid" 2>/dev/null || true
    pids+=("$pid"); names+=("$name")
  done
  local deadline=$((SECONDS + 10)) left
  while ((SECONDS < deadline)); do
    left=0
    for pid in "${pids[@]}"; do running "$pid" && left=1; done
    ((left)) || break
    sleep 0.1
  done
  for pid in "${pids[@]}"; do running "$pid" && kill -KILL "$pid" 2>/dev/null; done
  for i in "${!pids[@]}"; do echo "slurm-local: stopped ${names[$i]} (pid ${pids[$i]})"; done
  return 0
}

status() {
  local d
  for d in munged slurmctld slurmd; do
    if alive "$d"; then echo "$d: running (pid $(cat "$DIR/$d.pid"))"; else echo "$d: not started by this script"; fi
  done
  [[ -f $CONF ]] || { echo "no $CONF"; return 1; }
  SLURM_CONF=$CONF timeout 5 sinfo || { echo "sinfo: no answer from slurmctld"; return 1; }
}

case ${1:-} in
  install) do_install ;;
  up) up ;;
  down) down ;;
  status) status ;;
  env) echo "export SLURM_CONF=$CONF" ;;
  conf) write_conf ;;
  *) echo "usage: $0 install|up|down|status|env|conf   (scratch folder: $DIR)" >&2; exit 2 ;;
esac
