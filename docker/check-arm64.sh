#!/usr/bin/env bash
# Check the robot's install on aarch64 (the TurtleBot3's Raspberry Pi 4) on a Debian/Ubuntu
# x86_64 machine, under qemu user-mode emulation. Not part of `make test` (minutes, root, network).
#
#   sudo docker/check-arm64.sh [--install-host-tools]   # the first run builds the root, later ones reuse it
#
# Steps, each printed as PASS/FAIL with its wall time (exit 1 at the first FAIL, 2 on a usage error):
#   host-tools   qemu user-mode for aarch64 with an enabled binfmt_misc entry, debootstrap (apt-get with
#                --install-host-tools)
#   rootfs       an arm64 Debian root (debootstrap, minbase + python3 + python3-venv), built once under
#                --dir and reused (--rebuild to start again)
#   python       aarch64 Python >= 3.10 runs in it
#   install      a venv there with the robot's requirements (tb3nav[bridge]: numpy, onnxruntime, pyyaml,
#                eclipse-zenoh, rosbags, mcap, cryptography; pins from docker/requirements-sim.txt), then
#                tb3nav from this working tree (a copy of its tracked and untracked, not ignored files)
#   imports      numpy, onnxruntime (and one inference of the model), zenoh, rosbags import on aarch64
#   check        tb3nav run --check MODEL on aarch64
#   closed-loop  tb3nav demo on this host (mock robot, goals, ground-truth judge; x86_64) with its runtime
#                (tb3nav run, zenoh) started in the aarch64 root: exit 0 only if every goal is reached
#
# qemu 7.2 (Debian 12) gives an aarch64 guest the host's x86 /proc/cpuinfo; onnxruntime's cpuinfo
# library then crashes (SIGSEGV) on import when /sys lists the CPUs. So the root gets an emulated
# Cortex-A72 /proc/cpuinfo (the Pi 4's CPU), bind-mounted over the real one; --host-cpuinfo leaves
# the host's in place (reproduces the crash); qemu 10 emulates /proc/cpuinfo itself. Details and
# timings: docs/robot.md, "Checking the arm64 install".
set -uo pipefail
COMMAND_LINE="docker/check-arm64.sh${*:+ $*}"

REPO=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
DIR=${TB3NAV_ARM64_DIR:-/var/tmp/tb3nav-arm64}
SUITE=bookworm
MIRROR=http://deb.debian.org/debian
QEMU_CPU_MODEL=cortex-a72
ORT_VERSION=$(sed -n 's/^onnxruntime==//p' "$REPO/docker/requirements-sim.txt")
MODEL=$REPO/models/general.onnx
GOALS=3
STAGE=2
RATE_FACTOR=2
HOST_PYTHON=${TB3NAV_HOST_PYTHON:-$REPO/.venv/bin/python}
INSTALL_TOOLS=0
REBUILD=0
HOST_CPUINFO=0
DRY_RUN=0
REPORT=

usage() {
    cat <<EOF
usage: docker/check-arm64.sh [options]

Check tb3nav's robot install on aarch64 under qemu (run as root on Debian/Ubuntu x86_64).

options:
  --dir DIR             cache: the arm64 root and its venv (default \$TB3NAV_ARM64_DIR or
                        /var/tmp/tb3nav-arm64; inside the repository only under a git-ignored path)
  --rebuild             build the arm64 root again instead of reusing the cached one
  --install-host-tools  apt-get install what is missing of qemu-user-static, binfmt-support, debootstrap
                        (default: fail naming the packages)
  --suite NAME          Debian suite of the root (default: $SUITE, Python 3.11)
  --mirror URL          Debian mirror (default: $MIRROR)
  --qemu-cpu MODEL      QEMU_CPU for the guest (default: $QEMU_CPU_MODEL, the Pi 4's; e.g. max, neoverse-n1)
  --onnxruntime VER     onnxruntime version to install (default: $ORT_VERSION, docker/requirements-sim.txt)
  --host-cpuinfo        leave the host's x86 /proc/cpuinfo in the root (onnxruntime's import then
                        crashes under qemu 7.2; for reproducing it)
  --model PATH          ONNX model under the repository (default: models/general.onnx)
  --goals N             closed loop: goals to reach (default: $GOALS, ROBOTIS stage $STAGE)
  --rate-factor X       closed loop: sim seconds per wall second (default: $RATE_FACTOR; the mock robot
                        waits up to 1 s for each scan's answer, so a slow emulation slows the sim instead
                        of changing the outcome)
  --host-python PATH    this host's Python with tb3nav[demo] (default \$TB3NAV_HOST_PYTHON or .venv/bin/python)
  --report FILE         JSON report of the steps (default: out/arm64/check-arm64.json)
  --dry-run             print the settings and the steps' commands, change nothing (no root needed)
  -h, --help            show this help and exit

exit codes: 0 every step passed, 1 a step failed (named, with its log), 2 usage error
EOF
}

die_usage() { echo "check-arm64: $1" >&2; echo "run docker/check-arm64.sh --help for the options" >&2; exit 2; }

need_value() { [[ $# -ge 2 && -n $2 ]] || die_usage "$1 needs a value"; }

while [[ $# -gt 0 ]]; do
    case $1 in
        --dir) need_value "$@"; DIR=$2; shift 2 ;;
        --rebuild) REBUILD=1; shift ;;
        --install-host-tools) INSTALL_TOOLS=1; shift ;;
        --suite) need_value "$@"; SUITE=$2; shift 2 ;;
        --mirror) need_value "$@"; MIRROR=$2; shift 2 ;;
        --qemu-cpu) need_value "$@"; QEMU_CPU_MODEL=$2; shift 2 ;;
        --onnxruntime) need_value "$@"; ORT_VERSION=$2; shift 2 ;;
        --host-cpuinfo) HOST_CPUINFO=1; shift ;;
        --model) need_value "$@"; MODEL=$2; shift 2 ;;
        --goals) need_value "$@"; GOALS=$2; shift 2 ;;
        --rate-factor) need_value "$@"; RATE_FACTOR=$2; shift 2 ;;
        --host-python) need_value "$@"; HOST_PYTHON=$2; shift 2 ;;
        --report) need_value "$@"; REPORT=$2; shift 2 ;;
        --dry-run) DRY_RUN=1; shift ;;
        -h|--help) usage; exit 0 ;;
        *) die_usage "unknown argument: $1" ;;
    esac
done

[[ $GOALS =~ ^[1-9][0-9]*$ ]] || die_usage "--goals: expected a positive integer, got '$GOALS'"
[[ $RATE_FACTOR =~ ^[0-9]+([.][0-9]+)?$ ]] && [[ $RATE_FACTOR != 0 ]] \
    || die_usage "--rate-factor: expected a positive number, got '$RATE_FACTOR'"
[[ $ORT_VERSION =~ ^[0-9]+(\.[0-9]+)*$ ]] || die_usage "--onnxruntime: expected a version such as 1.32.0, got '$ORT_VERSION'"
[[ $QEMU_CPU_MODEL =~ ^[a-z0-9_.-]+$ ]] || die_usage "--qemu-cpu: expected a qemu CPU model name, got '$QEMU_CPU_MODEL'"
[[ $DIR = /* ]] || DIR=$PWD/$DIR
DIR=${DIR%/}
[[ $MODEL = /* ]] || MODEL=$PWD/$MODEL
[[ -f $MODEL ]] || die_usage "--model $MODEL: no such file"
MODEL=$(cd "$(dirname "$MODEL")" && pwd)/$(basename "$MODEL")
[[ $MODEL = "$REPO"/* ]] || die_usage "--model $MODEL: must be inside $REPO (the root sees the repository only)"
case $DIR/ in
    "$REPO"/*)  # the root must not land in the git worktree
        git -C "$REPO" check-ignore -q "$DIR" 2>/dev/null \
            || die_usage "--dir $DIR: inside the repository but not git-ignored (use out/... or /var/tmp/...)" ;;
esac
[[ -n $REPORT ]] || REPORT=$REPO/out/arm64/check-arm64.json
ROOTFS=$DIR/rootfs
VENV=/opt/tb3nav-venv          # inside the root
LOGS=$REPO/out/arm64           # git-ignored (/out/)
CPUINFO=$DIR/cpuinfo-cortex-a72
SRC=/tmp/tb3nav-src            # inside the root: the working tree's copy that pip installs
CONSTRAINTS=/tmp/tb3nav-constraints.txt

# The guest's environment: nothing of this host's (its pip config, venv, PYTHONPATH) leaks in.
GUEST_ENV=(env -i PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin HOME=/root LANG=C.UTF-8
           QEMU_CPU="$QEMU_CPU_MODEL" PIP_CERT=/etc/ssl/certs/tb3nav-host-ca.crt PIP_DISABLE_PIP_VERSION_CHECK=1
           PIP_ROOT_USER_ACTION=ignore PYTHONUNBUFFERED=1)
for v in http_proxy https_proxy no_proxy HTTP_PROXY HTTPS_PROXY NO_PROXY; do
    [[ -n ${!v:-} ]] && GUEST_ENV+=("$v=${!v}")
done
IN_ROOT=(nice -n 19 "${GUEST_ENV[@]}" chroot "$ROOTFS")
DEMO=(nice -n 19 "$HOST_PYTHON" -m tb3nav demo --stage "$STAGE" --goals "$GOALS" --rate-factor "$RATE_FACTOR"
      --lockstep-ms 1000 --model "$MODEL" --out "$LOGS/demo" --no-record
      --runtime-command "$(printf '%q ' "${IN_ROOT[@]}" "$VENV/bin/tb3nav")")

if [[ $DRY_RUN = 1 ]]; then
    cat <<EOF
check-arm64 (dry run): nothing is changed
  repository   $REPO
  cache        $DIR (root: $ROOTFS, $( [[ -f $ROOTFS/.tb3nav-rootfs ]] && echo "cached" || echo "to build"))
  root         debootstrap --arch=arm64 --variant=minbase --include=python3,python3-venv,ca-certificates $SUITE $ROOTFS $MIRROR
  qemu cpu     QEMU_CPU=$QEMU_CPU_MODEL, /proc/cpuinfo: $( [[ $HOST_CPUINFO = 1 ]] && echo "the host's" || echo "emulated Cortex-A72 ($CPUINFO)")
  install      pip install -c $CONSTRAINTS '$SRC[bridge]' (onnxruntime==$ORT_VERSION) into $VENV
  check        $(printf "%q " "${IN_ROOT[@]}" "$VENV/bin/tb3nav" run --check "$MODEL")
  closed loop  $(printf "%q " "${DEMO[@]}")
  logs         $LOGS, report $REPORT
EOF
    exit 0
fi

[[ $(id -u) = 0 ]] || { echo "check-arm64: needs root (debootstrap, chroot, mounts): sudo $0 $*" >&2; exit 2; }

mkdir -p "$LOGS" "$DIR"
STEPS_JSON=()
T_START=$SECONDS
REVISION=$(git -C "$REPO" rev-parse HEAD 2>/dev/null)  # what gets installed: this commit, plus the changes when dirty
DIRTY=$(git -C "$REPO" status --porcelain --untracked-files=no 2>/dev/null | grep -q . && echo true || echo false)

mounts_under() {  # the mount points at or below $1, deepest first (mountinfo's 5th field, octal escapes kept)
    awk -v d="$1" '$5 == d || index($5, d "/") == 1 { print $5 }' /proc/self/mountinfo | sort -r
}

unmount_under() {  # everything mounted in the root (this run's, or a killed run's); 1 if any is left
    local m
    for m in $(mounts_under "$1"); do
        umount -R "$m" 2>/dev/null || umount -lR "$m" 2>/dev/null || true
    done
    [[ -z $(mounts_under "$1") ]]
}

cleanup() {
    unmount_under "$ROOTFS" || echo "check-arm64: still mounted under $ROOTFS: $(mounts_under "$ROOTFS" | tr '\n' ' ')" >&2
}
trap cleanup EXIT
trap 'echo "check-arm64: interrupted" >&2; exit 130' INT TERM

json_str() { python3 -c 'import json,sys; print(json.dumps(sys.argv[1]))' "$1"; }

write_report() {  # $1: overall verdict
    local IFS=,
    mkdir -p "$(dirname "$REPORT")"
    cat > "$REPORT" <<EOF
{"command": $(json_str "$COMMAND_LINE"), "verdict": "$1", "wall_s": $((SECONDS - T_START)),
 "measured_utc": "$(date -u +%Y-%m-%dT%H:%M:%SZ)",
 "host": {"kernel": $(json_str "$(uname -srm)"), "cpus": $(nproc), "load_average_1min": $(cut -d' ' -f1 /proc/loadavg),
          "qemu": $(json_str "$(qemu_version)")},
 "settings": {"suite": "$SUITE", "qemu_cpu": "$QEMU_CPU_MODEL", "emulated_cpuinfo": $( [[ $HOST_CPUINFO = 1 ]] && echo false || echo true),
              "onnxruntime": "$ORT_VERSION", "goals": $GOALS, "stage": $STAGE, "rate_factor": $RATE_FACTOR},
 "git_revision": "$REVISION", "git_dirty": $DIRTY,
 "steps": [${STEPS_JSON[*]}]}
EOF
}

signal_note() {  # a guest killed by a signal: qemu-user exits 128+N like the shell does
    local rc=$1
    (( rc > 128 )) && echo " (killed by SIG$(kill -l $((rc - 128)) 2>/dev/null || echo $((rc - 128))))"
}

# step NAME DETAIL-COMMAND...: run the command with its output in $LOGS/NAME.log; PASS/FAIL with
# its wall time. The command's last output line is the step's detail.
step() {
    local name=$1; shift
    local log=$LOGS/$name.log t0=$SECONDS rc detail
    "$@" > "$log" 2>&1
    rc=$?
    detail=$(grep -v '^\s*$' "$log" | tail -1 | cut -c1-220)
    local dt=$((SECONDS - t0))
    STEPS_JSON+=("{\"step\": \"$name\", \"ok\": $( [[ $rc = 0 ]] && echo true || echo false), \"rc\": $rc, \"wall_s\": $dt, \"detail\": $(json_str "$detail")}")
    if [[ $rc = 0 ]]; then
        printf 'PASS %-12s %4ds  %s\n' "$name" "$dt" "$detail"
    else
        printf 'FAIL %-12s %4ds  exit %d%s; the end of %s:\n' "$name" "$dt" "$rc" "$(signal_note $rc)" "$log"
        tail -25 "$log" | sed 's/^/    /'
        write_report FAIL
        echo "check-arm64: FAIL at $name after $((SECONDS - T_START)) s (report $REPORT)"
        exit 1
    fi
}

# ---- the steps ------------------------------------------------------------------------------
# the interpreter the kernel runs for aarch64 binaries (binfmt_misc), as a file to ask --version
BINFMT=/proc/sys/fs/binfmt_misc/qemu-aarch64
qemu_version() { "$(readlink -f "$(sed -n 's/^interpreter //p' "$BINFMT" 2>/dev/null)")" --version 2>/dev/null | head -1; }

host_tools() {
    local missing=() tool
    [[ $(uname -m) = x86_64 ]] || { echo "this host is $(uname -m), not x86_64"; return 1; }
    command -v apt-get > /dev/null || { echo "no apt-get: a Debian/Ubuntu host is needed"; return 1; }
    # qemu-user-static's qemu-aarch64-static (Debian 12, Ubuntu); from qemu 10 (Debian 13, backports)
    # qemu-user's qemu-aarch64 is the static one, registered by qemu-user-binfmt with systemd-binfmt
    command -v qemu-aarch64-static > /dev/null || command -v qemu-aarch64 > /dev/null || missing+=(qemu-user-static)
    command -v update-binfmts > /dev/null || [[ -x /usr/lib/systemd/systemd-binfmt ]] || missing+=(binfmt-support)
    command -v debootstrap > /dev/null || missing+=(debootstrap)
    if (( ${#missing[@]} )); then
        if [[ $INSTALL_TOOLS = 1 ]]; then
            apt-get update -q && DEBIAN_FRONTEND=noninteractive apt-get install -y -q "${missing[@]}" || return 1
        else
            echo "missing: ${missing[*]}; install them (apt-get install ${missing[*]}) or rerun with --install-host-tools"
            return 1
        fi
    fi
    if [[ ! -e /proc/sys/fs/binfmt_misc/register ]]; then
        mount -t binfmt_misc binfmt_misc /proc/sys/fs/binfmt_misc || { echo "cannot mount binfmt_misc"; return 1; }
    fi
    if ! grep -qx enabled "$BINFMT" 2>/dev/null; then  # registered at boot normally; a container may need it now
        command -v update-binfmts > /dev/null && update-binfmts --enable qemu-aarch64
        for tool in /usr/lib/systemd/systemd-binfmt /lib/systemd/systemd-binfmt; do
            grep -qx enabled "$BINFMT" 2>/dev/null || { [[ -x $tool ]] && "$tool"; }
        done
    fi
    grep -qx enabled "$BINFMT" 2>/dev/null \
        || { echo "no enabled binfmt_misc entry qemu-aarch64 (update-binfmts --enable qemu-aarch64, or systemd-binfmt)"; return 1; }
    # without the F flag, the kernel looks for the interpreter inside the root
    if ! grep -q '^flags:.*F' "$BINFMT"; then
        INTERP=$(sed -n 's/^interpreter //p' "$BINFMT")
    fi
    echo "$(qemu_version), binfmt $(sed -n 's/^flags: /flags /p' "$BINFMT"), $(debootstrap --version)"
}

rootfs() {
    # never remove a root with something mounted in it (the repository's bind mount is the same
    # file system, so rm --one-file-system would go into it)
    unmount_under "$ROOTFS" && unmount_under "$ROOTFS.partial" || { echo "cannot unmount what is mounted in $ROOTFS"; return 1; }
    [[ $REBUILD = 1 ]] && rm -rf --one-file-system "$ROOTFS"
    if [[ -f $ROOTFS/.tb3nav-rootfs ]]; then
        echo "reused $ROOTFS ($(cat "$ROOTFS/.tb3nav-rootfs"))"
        return 0
    fi
    rm -rf --one-file-system "$ROOTFS.partial"
    nice -n 19 debootstrap --arch=arm64 --variant=minbase --include=python3,python3-venv,ca-certificates \
        "$SUITE" "$ROOTFS.partial" "$MIRROR" || return 1
    rm -rf --one-file-system "$ROOTFS"
    mv "$ROOTFS.partial" "$ROOTFS"
    echo "debootstrap arm64 $SUITE, built $(date -u +%Y-%m-%dT%H:%M:%SZ)" > "$ROOTFS/.tb3nav-rootfs"
    echo "built $ROOTFS ($(du -sh "$ROOTFS" | cut -f1))"
}

mount_in_root() {  # mount_in_root TARGET mount-args...
    local target=$1; shift
    mount "$@" "$target"
}

prepare_root() {  # not a step of its own: part of python (mounts, DNS, the host's CA bundle)
    cp /etc/resolv.conf "$ROOTFS/etc/resolv.conf"
    cp /etc/ssl/certs/ca-certificates.crt "$ROOTFS/etc/ssl/certs/tb3nav-host-ca.crt"  # a TLS-inspecting proxy's CA too
    unmount_under "$ROOTFS" || return 1
    if [[ -n ${INTERP:-} ]]; then
        mkdir -p "$ROOTFS$(dirname "$INTERP")" && cp "$INTERP" "$ROOTFS$INTERP"
    fi
    mount_in_root "$ROOTFS/proc" -t proc proc || return 1
    mount_in_root "$ROOTFS/sys" --rbind /sys && mount --make-rslave "$ROOTFS/sys" || return 1
    mount_in_root "$ROOTFS/dev" --rbind /dev && mount --make-rslave "$ROOTFS/dev" || return 1
    if [[ $HOST_CPUINFO = 0 ]]; then  # a Cortex-A72 per CPU the host's /sys lists (Linux arm64's format)
        local n
        : > "$CPUINFO"
        for (( n=0; n<$(nproc --all); n++ )); do
            printf 'processor\t: %d\nBogoMIPS\t: 108.00\nFeatures\t: fp asimd evtstrm crc32 cpuid\nCPU implementer\t: 0x41\nCPU architecture: 8\nCPU variant\t: 0x0\nCPU part\t: 0xd08\nCPU revision\t: 3\n\n' "$n" >> "$CPUINFO"
        done
        mount_in_root "$ROOTFS/proc/cpuinfo" --bind "$CPUINFO" || return 1
    fi
    mkdir -p "$ROOTFS$REPO"
    mount_in_root "$ROOTFS$REPO" --bind "$REPO" && mount -o remount,bind,ro "$ROOTFS$REPO" || return 1
}

python_check() {
    prepare_root || { echo "mounting /proc, /sys, /dev and the repository in the root failed"; return 1; }
    "${IN_ROOT[@]}" python3 -c 'import platform, sys
assert platform.machine() == "aarch64", platform.machine()
assert sys.version_info >= (3, 10), sys.version
print(f"{platform.machine()} Python {platform.python_version()} ({platform.libc_ver()[0]} {platform.libc_ver()[1]})")'
}

install() {
    # the constraints: docker/requirements-sim.txt's pins, onnxruntime's replaced by --onnxruntime
    sed "s/^onnxruntime==.*/onnxruntime==$ORT_VERSION/" "$REPO/docker/requirements-sim.txt" > "$ROOTFS$CONSTRAINTS"
    rm -rf "$ROOTFS$SRC" && mkdir -p "$ROOTFS$SRC" || return 1
    (cd "$REPO" && git ls-files -z -co --exclude-standard \
        | tar --null --ignore-failed-read -T - -cf - 2>/dev/null) | tar -C "$ROOTFS$SRC" -xf - || return 1
    [[ -x $ROOTFS$VENV/bin/pip ]] || "${IN_ROOT[@]}" python3 -m venv "$VENV" || return 1
    "${IN_ROOT[@]}" "$VENV/bin/pip" install -c "$CONSTRAINTS" "$SRC[bridge]" || return 1
    "${IN_ROOT[@]}" "$VENV/bin/pip" install --no-deps --force-reinstall "$SRC" || return 1
    "${IN_ROOT[@]}" "$VENV/bin/python" -c 'import importlib.metadata as m
print(", ".join(f"{p} {m.version(p)}" for p in ("tb3nav", "numpy", "onnxruntime", "eclipse-zenoh", "rosbags", "pyyaml")))'
}

imports() {
    local rc hint=
    "${IN_ROOT[@]}" "$VENV/bin/python" -c "import onnxruntime"
    rc=$?
    if (( rc != 0 )); then
        [[ $HOST_CPUINFO = 1 ]] && hint="; the root has the host's x86 /proc/cpuinfo (--host-cpuinfo), which crashes onnxruntime's cpuinfo under qemu 7.2 (docs/robot.md)"
        echo "import onnxruntime failed on aarch64: exit $rc$(signal_note $rc)$hint"
        return 1
    fi
    "${IN_ROOT[@]}" "$VENV/bin/python" - "$MODEL" <<'EOF'
import importlib.metadata, platform, sys
import numpy as np
import onnxruntime as ort
import rosbags
import zenoh
s = ort.InferenceSession(sys.argv[1], providers=["CPUExecutionProvider"])
i = s.get_inputs()[0]
q = s.run(None, {i.name: np.zeros([d if isinstance(d, int) else 1 for d in i.shape], np.float32)})[0]
assert q.shape[0] == 1 and np.isfinite(q).all(), q
print(f"{platform.machine()}: numpy {np.__version__}, onnxruntime {ort.__version__}, zenoh {importlib.metadata.version('eclipse-zenoh')}, "
      f"rosbags; one inference of {i.shape}: {q.shape[1]} finite Q values")
EOF
}

run_check() {
    "${IN_ROOT[@]}" "$VENV/bin/tb3nav" run --check "$MODEL" > "$LOGS/run-check.json" || return 1
    python3 - "$LOGS/run-check.json" <<'EOF'
import json, sys
c = json.load(open(sys.argv[1]))
contract, safety = c["contract"], c["controller"]["safety"]
print(f"contract v{contract['version']}, robot {c['robot_model']}, {len(contract['actions']['omegas_rad_s'])} actions, "
      f"{len(contract['state']['beam_angles_deg'])} beams, safety layer {'on' if safety['enabled'] else 'off'}")
EOF
}

closed_loop() {
    "$HOST_PYTHON" -c 'import tb3nav.bridge.demo, zenoh' 2>/dev/null \
        || { echo "$HOST_PYTHON cannot import tb3nav's demo (make demo, or --host-python PATH)"; return 1; }
    "${DEMO[@]}" || { echo "the demo failed (exit $?): see $LOGS/demo/runtime.log and mock_robot.log"; return 1; }
    grep -q "tb3nav: receiving /scan" "$LOGS/demo/runtime.log" \
        || { echo "the runtime never received a scan ($LOGS/demo/runtime.log)"; return 1; }
    # the runtime's interpreter in the root is an aarch64 ELF (e_machine 0xb7): no x86 Python there
    python3 - "$ROOTFS" "$VENV/bin/python" "$LOGS/demo/demo_summary.json" <<'EOF'
import json, os, struct, sys
root, exe, summary = sys.argv[1:]
while os.path.islink(root + exe):  # resolve inside the root
    link = os.readlink(root + exe)
    exe = link if link.startswith("/") else os.path.join(os.path.dirname(exe), link)
with open(root + exe, "rb") as f:
    head = f.read(20)
machine = struct.unpack("<H", head[18:20])[0]
assert head[:4] == b"\x7fELF" and machine == 0xB7, (exe, hex(machine))
s = json.load(open(summary))["summary"]
lat = s["scan_to_cmd_ms"]
print(f"runtime {exe} (aarch64 ELF): {s['reached']}/{s['goals']} goals reached, {s['collisions']} collisions, "
      f"{s['timeouts']} timeouts; scan -> cmd_vel at the mock robot p50 {lat['p50']:.1f} ms, p99 {lat['p99']:.1f} ms "
      f"(n {lat['n']})")
EOF
}

echo "check-arm64: root $ROOTFS, QEMU_CPU=$QEMU_CPU_MODEL, onnxruntime $ORT_VERSION, logs $LOGS"
step host-tools host_tools
step rootfs rootfs
step python python_check
step install install
step imports imports
step check run_check
step closed-loop closed_loop
write_report PASS
echo "check-arm64: PASS, every step, in $((SECONDS - T_START)) s (report $REPORT)"

