#!/usr/bin/env bash
# Mitsuba's fast llvm_* variants need a recent libLLVM: Dr.Jit 1.x aborts with libLLVM 15
# ("Cannot select: fminimum", seen here) and works with Debian's libllvm19. Find one >= 16;
# as root install libllvm19 when none is found. Never fails the set-up: without it gensss
# falls back to scalar_rgb with a warning (gensss.render.variants).
set -u
found=$(ls /usr/lib/*-linux-gnu/libLLVM*.so* /usr/lib/llvm-*/lib/libLLVM*.so* 2>/dev/null \
  | grep -E 'libLLVM(-|\.so\.)(1[6-9]|[2-9][0-9])' | head -n 1)
if [ -n "$found" ]; then echo "libLLVM found: $found"; exit 0; fi
if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
  echo "installing Debian's libllvm19 for Mitsuba's llvm variants"
  if apt-get install -y -qq libllvm19 >/dev/null 2>&1 || \
     { apt-get update -qq >/dev/null 2>&1 && apt-get install -y -qq libllvm19 >/dev/null 2>&1; }; then
    echo "libllvm19 installed"; exit 0
  fi
fi
echo "warning: no libLLVM >= 16 found; Mitsuba will use scalar_rgb (slow)."
echo "         install it with: apt-get install -y libllvm19 (as root), or set DRJIT_LIBLLVM_PATH"
exit 0
