#!/usr/bin/env bash
# Bootstrap: Debian's libllvm19 (Dr.Jit 1.5 aborts with LLVM 15), then a virtualenv with the
# lab and its dependencies. Idempotent: every step checks before it installs.
set -euo pipefail
python=${1:-python3}
venv=${2:-.venv}

if ! ls /usr/lib/*/libLLVM-19.so* /usr/lib/llvm-19/lib/libLLVM*.so* >/dev/null 2>&1; then
    sudo=""; [ "$(id -u)" -ne 0 ] && sudo="sudo"
    $sudo apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq libllvm19 >/dev/null
fi

[ -x "$venv/bin/python" ] || "$python" -m venv "$venv"
pip="$venv/bin/python -m pip --disable-pip-version-check -q"
# torch first and pinned: 2.13.0 is the CPU build on this machine's disk; letting a resolver
# pick torch would pull a multi-GB CUDA build.
$pip install torch==2.13.0
$pip install -e ".[test]"
