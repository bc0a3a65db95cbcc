#!/usr/bin/env bash
# Mitsuba's fast llvm_* variants need libLLVM >= 15. Find one; as root install Debian's libllvm19
# when none is found. Never fails the set-up: without LLVM gensss falls back to scalar_rgb.
set -u
found=$(ls /usr/lib/x86_64-linux-gnu/libLLVM*.so* /usr/lib/llvm-*/lib/libLLVM*.so* 2>/dev/null \
  | grep -E 'LLVM(-|\.so\.)(1[5-9]|[2-9][0-9])' | head -n 1)
if [ -n "$found" ]; then echo "libLLVM found: $found"; exit 0; fi
if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
  echo "installing Debian's libllvm19 for Mitsuba's llvm variants"
  (apt-get install -y -qq libllvm19 >/dev/null 2>&1 || { apt-get update -qq >/dev/null 2>&1 && apt-get install -y -qq libllvm19 >/dev/null 2>&1; }) \
    && echo "libllvm19 installed" && exit 0
fi
echo "warning: no libLLVM >= 15 found; Mitsuba will use scalar_rgb (slow)."
echo "         install it with: apt-get install -y libllvm19 (as root)"
exit 0
