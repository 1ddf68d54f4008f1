#!/bin/sh
# Cargo runner of headway-ecu: boots ELF ($1) on QEMU's mps2-an386 with UART0
# on a TCP server socket. PORT from HEADWAY_ECU_PORT (default 7777), QEMU
# from HEADWAY_QEMU (default qemu-system-arm on PATH). `nodelay=on` matters:
# without it every reply waits ~45 ms (Nagle). Extra arguments go to QEMU.
set -eu
ELF="$1"
shift
PORT="${HEADWAY_ECU_PORT:-7777}"
QEMU="${HEADWAY_QEMU:-qemu-system-arm}"
echo "headway-ecu: UART0 (SLCAN) on tcp://127.0.0.1:$PORT" >&2
exec "$QEMU" -machine mps2-an386 -cpu cortex-m4 -nographic -monitor none \
  -semihosting-config enable=on,target=native \
  -serial "tcp:127.0.0.1:$PORT,server=on,wait=off,nodelay=on" \
  -kernel "$ELF" "$@"
