#!/usr/bin/env bash
# An emulated cluster on one machine (issue 22, docs/netcluster.md): N network namespaces as nodes,
# each with a veth to one bridge, an address that exists only inside its namespace and a hostname
# of its own (unshare --uts: MPICH groups ranks by hostname and would use shared memory between
# ranks it thinks share a node); each node's link shaped with tc tbf both ways (netem is not in
# this kernel); each node a fixed CPU share (a cgroup's CPU quota, optionally taskset); then
# MPICH's hydra runs the command with one rank per node, MPI over TCP (UCX_TLS=tcp,self), through
# a launcher that enters the node's namespace. Everything made here is removed on exit, also on
# failure or Ctrl-C. Root only.
#
#   bench/netcluster.sh [--nodes N] [--rate 100mbit|1gbit|10gbit] [--cpus Q] [--pin 'L0;L1;...']
#                       [--keep-env] -- COMMAND [ARGS...]
#     --nodes N   nodes = MPI ranks, one per node (default 3)
#     --rate R    each node's link, each way (default 1gbit)
#     --cpus Q    CPU quota per node, in CPUs (e.g. 0.5, 1; default: none)
#     --pin L     taskset CPU list per node, ';'-separated (node i gets the i-th, cycling)
#   e.g. bench/netcluster.sh --nodes 3 --rate 1gbit -- build/bench/pprt-bcast-bench --mib 100
# The hydra options it uses are printed; extra mpiexec options go in NETCLUSTER_MPIEXEC_ARGS.
set -euo pipefail

usage() { sed -n '2,18p' "$0" | sed 's/^# \{0,1\}//' >&2; exit 2; }
nodes=3 rate=1gbit cpus="" pin=""
while [ $# -gt 0 ]; do
  case "$1" in
    --nodes) nodes=${2:?--nodes needs a value}; shift 2 ;;
    --rate) rate=${2:?--rate needs a value}; shift 2 ;;
    --cpus) cpus=${2:?--cpus needs a value}; shift 2 ;;
    --pin) pin=${2:?--pin needs a value}; shift 2 ;;
    --) shift; break ;;
    -h|--help) usage ;;
    *) echo "netcluster: unknown option '$1' (the command goes after --)" >&2; usage ;;
  esac
done
[ $# -gt 0 ] || { echo "netcluster: no command after --" >&2; usage; }
[[ "$nodes" =~ ^[0-9]+$ ]] && [ "$nodes" -ge 1 ] && [ "$nodes" -le 32 ] || { echo "netcluster: --nodes must be 1..32" >&2; exit 2; }
case "$rate" in
  100mbit) rate_bytes=12500000 ;;
  1gbit) rate_bytes=125000000 ;;
  10gbit) rate_bytes=1250000000 ;;
  *) echo "netcluster: --rate must be 100mbit, 1gbit or 10gbit" >&2; exit 2 ;;
esac
if [ -n "$cpus" ] && ! awk -v q="$cpus" 'BEGIN { exit !(q + 0 > 0 && q + 0 <= 1024) }'; then
  echo "netcluster: --cpus must be a positive number of CPUs" >&2; exit 2
fi
[ "$(id -u)" = 0 ] || { echo "netcluster: needs root (network namespaces, tc, cgroups)" >&2; exit 1; }
for tool in ip tc unshare mpiexec; do
  command -v "$tool" > /dev/null || { echo "netcluster: '$tool' not found" >&2; exit 1; }
done
# (Read whole, not piped into grep -q: with pipefail, an early grep exit fails mpiexec on SIGPIPE.)
version=$(mpiexec --version 2>/dev/null || true)
grep -q HYDRA <<< "$version" || { echo "netcluster: mpiexec is not MPICH's hydra" >&2; exit 1; }

# Names unique to this run (interface names have at most 15 characters).
tag=nc$(printf %04x $(($$ % 65536)))
br=${tag}br
# A /24 no interface of this machine uses.
net=""
for k in $(seq $(($$ % 200)) 255) $(seq 0 $(($$ % 200))); do
  if ! ip -4 -o addr | grep -q " 10\.213\.$k\."; then net=10.213.$k; break; fi
done
[ -n "$net" ] || { echo "netcluster: no free 10.213.x.0/24" >&2; exit 1; }
work=$(mktemp -d /tmp/netcluster.XXXXXX)
cgroot=""
made_br=0
made_ns=()
mpi_pid=""


cleanup() {
  local rc=$?
  set +ex
  trap '' INT TERM  # a second Ctrl-C must not cut the cleanup short
  if [ -n "$mpi_pid" ] && kill -0 "$mpi_pid" 2>/dev/null; then
    kill -TERM "$mpi_pid" 2>/dev/null; sleep 1; kill -9 "$mpi_pid" 2>/dev/null
  fi
  # This run's processes: whatever still lives in its namespaces (ranks, hydra proxies).
  for ns in "${made_ns[@]}"; do
    for pid in $(ip netns pids "$ns" 2>/dev/null); do kill -9 "$pid" 2>/dev/null; done
  done
  for ns in "${made_ns[@]}"; do ip netns del "$ns" 2>/dev/null; done  # takes its veth pair along
  [ "$made_br" = 1 ] && ip link del "$br" 2>/dev/null
  if [ -n "$cgroot" ] && [ -d "$cgroot" ]; then
    for d in "$cgroot"/n*; do [ -d "$d" ] && rmdir "$d" 2>/dev/null; done
    rmdir "$cgroot" 2>/dev/null || echo "netcluster: could not remove $cgroot" >&2
  fi
  rm -rf "$work"
  exit "$rc"
}
trap cleanup EXIT
trap 'exit 130' INT TERM

# The bridge: the nodes' switch; its address (.254) is where mpiexec's control port listens.
ip link add "$br" type bridge
made_br=1
ip addr add "$net.254/24" dev "$br"
ip link set "$br" up

# Token bucket per direction: the rate, a burst of 10 ms of it (at least 64 KiB, the largest
# segment veth passes with offloads on), packets queued up to 100 ms before being dropped.
burst=$((rate_bytes / 100 > 65536 ? rate_bytes / 100 : 65536))
shape() { tc qdisc add dev "$1" root tbf rate "$rate" burst "$burst" latency 100ms; }

# CPU share: a cgroup per node (v2 cpu.max, or v1 cfs quota).
if [ -n "$cpus" ]; then
  period=100000
  quota=$(awk -v q="$cpus" -v p=$period 'BEGIN { printf "%d", q * p }')
  if [ -f /sys/fs/cgroup/cgroup.controllers ]; then
    grep -qw cpu /sys/fs/cgroup/cgroup.subtree_control || echo +cpu > /sys/fs/cgroup/cgroup.subtree_control
    cgroot=/sys/fs/cgroup/$tag
  elif [ -d /sys/fs/cgroup/cpu ]; then
    cgroot=/sys/fs/cgroup/cpu/$tag
  elif [ -f /sys/fs/cgroup/unified/cgroup.controllers ] && grep -qw cpu /sys/fs/cgroup/unified/cgroup.controllers; then
    cgroot=/sys/fs/cgroup/unified/$tag
  else
    echo "netcluster: no cgroup cpu controller for --cpus" >&2; exit 1
  fi
  mkdir "$cgroot"
fi

hosts=()
IFS=';' read -r -a pins <<< "${pin:-}"
: > "$work/nodes"
for ((i = 0; i < nodes; i++)); do
  ns=${tag}n$i
  ip netns add "$ns"
  made_ns+=("$ns")
  ip link add "${tag}h$i" type veth peer name "${tag}p$i"
  ip link set "${tag}p$i" netns "$ns"
  ip netns exec "$ns" ip link set "${tag}p$i" name eth0
  ip netns exec "$ns" ip addr add "$net.$((i + 1))/24" dev eth0
  ip netns exec "$ns" ip link set lo up
  ip netns exec "$ns" ip link set eth0 up
  ip link set "${tag}h$i" master "$br" up
  shape "${tag}h$i"                      # bridge -> node
  ip netns exec "$ns" bash -c "$(declare -f shape); rate=$rate burst=$burst; shape eth0"  # node -> bridge
  cg=""
  if [ -n "$cgroot" ]; then
    cg=$cgroot/n$i
    mkdir "$cg"
    if [ -f "$cg/cpu.max" ]; then echo "$quota $period" > "$cg/cpu.max"
    else echo "$period" > "$cg/cpu.cfs_period_us"; echo "$quota" > "$cg/cpu.cfs_quota_us"; fi
  fi
  cpu_list=""
  [ ${#pins[@]} -gt 0 ] && cpu_list=${pins[$((i % ${#pins[@]}))]}
  echo "$net.$((i + 1)) $ns node$i ${cg:--} ${cpu_list:--}" >> "$work/nodes"
  hosts+=("$net.$((i + 1)):1")
done

# hydra's "ssh": called as  launch.sh -x HOST COMMAND...  (COMMAND quoted for a remote shell).
# Runs COMMAND in HOST's namespace, under its own hostname, in its cgroup and on its CPUs.
cat > "$work/launch.sh" <<EOF
#!/usr/bin/env bash
set -euo pipefail
while [ "\${1:-}" != "" ] && [ "\${1#-}" != "\$1" ]; do shift; done
host=\$1; shift
read -r _ ns name cg cpu_list < <(grep "^\$host " "$work/nodes") || { echo "netcluster: unknown host \$host" >&2; exit 1; }
prefix=""
[ "\$cpu_list" != "-" ] && prefix="taskset -c \$cpu_list"
# The cgroup first: ip netns exec mounts a fresh /sys, without the cgroup hierarchies.
[ "\$cg" != "-" ] && echo \$\$ > "\$cg/cgroup.procs"
exec ip netns exec "\$ns" unshare --uts /bin/sh -c "hostname \$name; exec \$prefix \$*"
EOF
chmod +x "$work/launch.sh"

hostlist=$(IFS=,; echo "${hosts[*]}")
echo "netcluster: $nodes nodes $net.1-$nodes (namespaces ${tag}n*, bridge $br at $net.254), tbf $rate each way" \
  "(burst $burst B)${cpus:+, $cpus CPU per node}${pin:+, pinned $pin}" >&2
cmd=(mpiexec -launcher ssh -launcher-exec "$work/launch.sh" -iface "$br" -hosts "$hostlist" -n "$nodes"
  -genv UCX_TLS tcp,self -genv UCX_NET_DEVICES eth0 ${NETCLUSTER_MPIEXEC_ARGS:-} "$@")
echo "netcluster: ${cmd[*]}" >&2
# In the background, waited for: a signal to this script then runs its trap at once (bash runs
# traps only after a foreground child ends), and the cleanup ends mpiexec.
"${cmd[@]}" < /dev/null &
mpi_pid=$!
wait "$mpi_pid"
