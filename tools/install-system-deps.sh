#!/bin/sh
# What the system must provide before `pip install`: LLVM 19's shared library, which Dr.Jit's
# CPU backend (Mitsuba's llvm_ad_rgb variant) loads at run time — with the LLVM 15 of Debian 12
# some of the renderer's kernels abort the process. With --test also headless Chromium, for the
# report's browser tests (they skip with a reason without it).
#
# Installs through apt-get on Debian or Ubuntu when run as root (or with sudo). Anywhere else it
# only says what is missing and exits 0: the Python install goes on, and the renderer stops with
# one line naming the missing library when it is first used.
set -eu

need=""
ldconfig -p 2>/dev/null | grep -q 'libLLVM.so.19\|libLLVM-19' || need=" libllvm19"
if [ "${1:-}" = "--test" ] && ! command -v chromium >/dev/null 2>&1; then
  need="$need chromium"
fi
[ -z "$need" ] && exit 0

if command -v apt-get >/dev/null 2>&1; then
  if [ "$(id -u)" = 0 ]; then
    sudo=""
  elif command -v sudo >/dev/null 2>&1 && sudo -n true 2>/dev/null; then
    sudo="sudo -n"
  else
    echo "install-system-deps: not root: run 'sudo apt-get install$need' yourself" >&2
    exit 0
  fi
  echo "install-system-deps: installing$need" >&2
  if $sudo apt-get update -qq && DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq $need >/dev/null; then
    exit 0
  fi
  echo "install-system-deps: apt-get could not install$need (see README, Quick start)" >&2
  exit 0
fi
echo "install-system-deps: no apt-get here: install$need with your system's package manager (see README, Quick start)" >&2
exit 0
