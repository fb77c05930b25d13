#!/usr/bin/env bash
# Every test of the workspace, with what they need installed or made first:
#
#   tests/run.sh [cargo test arguments…]
#
# Before anything is built it makes sure of:
#   * Python with iceoryx2's package at the crate's version (Cargo.lock) and
#     MuJoCo's (mujoco==4.2.0, the outside plant's tests), in a
#     virtual environment of its own under the build directory
#     (${CARGO_TARGET_DIR:-target}/neuromesh-py), for tests/system_python.rs;
#   * iproute2's `ip` and root, for the two hosts in network namespaces
#     (tests/system_distributed.rs);
#   * root and util-linux's `unshare`, for the mesh in a 64 MB /dev/shm
#     (tests/system_shm.rs).
# As root it installs what is missing (apt-get, pip); otherwise it says what
# is missing and stops, unless those tests are opted out with
# NEUROMESH_TEST_SKIP (comma-separated: python, netns, shm). A test that cannot
# run and is not opted out fails naming what it lacks; the run ends with a
# line listing what was skipped. .ci/run calls this script.
set -euo pipefail
cd "$(dirname "$0")/.."

skip="${NEUROMESH_TEST_SKIP:-}"
opted_out() { [[ ",${skip// /}," == *",$1,"* ]]; }
root=false
[ "$(id -u)" = 0 ] && root=true
missing=()
apt_wanted=()

target="${CARGO_TARGET_DIR:-target}"
iceoryx2_version=$(awk '/^name = "iceoryx2"$/ { getline; gsub(/version = |"/, ""); print; exit }' Cargo.lock)
[ -n "$iceoryx2_version" ] || { echo "tests/run.sh: no iceoryx2 in Cargo.lock" >&2; exit 2; }

# Python with iceoryx2 (the example's tests).
venv="$target/neuromesh-py"
have_iceoryx2() { "$venv/bin/python" -c "import importlib.metadata as m, sys; sys.exit(m.version('iceoryx2') != '$iceoryx2_version')" 2> /dev/null; }
if ! opted_out python && ! have_iceoryx2; then
    if ! python3 -c "import venv, ensurepip" 2> /dev/null; then
        if $root; then apt_wanted+=(python3 python3-venv); else missing+=("python: python3 with its venv module (Debian: python3-venv), for tests/system_python.rs"); fi
    fi
fi

# iproute2 and root (two hosts in network namespaces).
if ! opted_out netns; then
    if ! $root; then
        missing+=("netns: root, to make two network namespaces joined by a veth pair (tests/system_distributed.rs)")
    elif ! command -v ip > /dev/null; then
        apt_wanted+=(iproute2)
    fi
fi

# root and unshare (a private 64 MB /dev/shm).
if ! opted_out shm; then
    if ! $root; then
        missing+=("shm: root, to mount a 64 MB tmpfs over /dev/shm in a mount namespace (tests/system_shm.rs)")
    elif ! command -v unshare > /dev/null; then
        apt_wanted+=(util-linux)
    fi
fi

if [ ${#missing[@]} -gt 0 ]; then
    echo "tests/run.sh: some tests cannot run on this machine as it is:" >&2
    printf '  %s\n' "${missing[@]}" >&2
    echo "Run as root (it installs what is missing), or opt those tests out, e.g." >&2
    echo "  NEUROMESH_TEST_SKIP=$(printf '%s\n' "${missing[@]}" | cut -d: -f1 | paste -sd,) tests/run.sh" >&2
    exit 2
fi

if [ ${#apt_wanted[@]} -gt 0 ]; then
    echo "installing ${apt_wanted[*]} (apt-get)"
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${apt_wanted[@]}" > /dev/null
fi
if ! opted_out python && ! have_iceoryx2; then
    echo "making $venv with iceoryx2==$iceoryx2_version (pip)"
    rm -rf "$venv"
    python3 -m venv "$venv"
    "$venv/bin/pip" install -q --disable-pip-version-check "iceoryx2==$iceoryx2_version"
    have_iceoryx2 || { echo "tests/run.sh: $venv/bin/python still cannot import iceoryx2 $iceoryx2_version" >&2; exit 2; }
fi
# MuJoCo, for the outside plant's tests (examples/python/mujoco_plant.py).
mujoco_version=4.2.0
have_mujoco() { "$venv/bin/python" -c "import importlib.metadata as m, sys; sys.exit(m.version('mujoco') != '$mujoco_version')" 2> /dev/null; }
if ! opted_out python && ! have_mujoco; then
    echo "installing mujoco==$mujoco_version into $venv (pip)"
    "$venv/bin/pip" install -q --disable-pip-version-check "mujoco==$mujoco_version"
    have_mujoco || { echo "tests/run.sh: $venv/bin/python still cannot import mujoco $mujoco_version" >&2; exit 2; }
fi
if ! opted_out python; then
    NEUROMESH_PYTHON="$(cd "$venv" && pwd)/bin/python"
    export NEUROMESH_PYTHON
fi

skip_log=$(mktemp)
trap 'rm -f "$skip_log"' EXIT
export NEUROMESH_SKIP_LOG="$skip_log"
status=0
cargo test --release --workspace --no-fail-fast "$@" || status=$?
if [ -s "$skip_log" ]; then
    echo "skipped (NEUROMESH_TEST_SKIP=$skip): $(sort -u "$skip_log" | paste -sd ';' | sed 's/;/; /g')"
else
    echo "skipped: none"
fi
exit $status
