#!/usr/bin/env bash
# Firmware checks: host unit tests of the protocol core (g++) against test_vectors.json, then
# the AVR build of the sketch with arduino-mk; prints flash/RAM use and fails over the
# board's limits (upload.maximum_size / maximum_data_size in arduino-core-avr's boards.txt).
# Usage: firmware/check.sh [--host-only]
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
board=leonardo
boards_txt="${TW_BOARDS_TXT:-${ARDUINO_DIR:-/usr/share/arduino}/hardware/arduino/avr/boards.txt}"  # override: tests

echo "== host tests (g++)"
mkdir -p "$here/host_tests/build"
g++ -std=c++17 -Wall -Wextra -Werror -O1 -fsanitize=address,undefined -fno-sanitize-recover=all -o "$here/host_tests/build/test_twproto" "$here/host_tests/test_twproto.cpp"
ASAN_OPTIONS="${ASAN_OPTIONS:-detect_leaks=0}" "$here/host_tests/build/test_twproto" "$here/test_vectors.json"
[[ "${1:-}" == "--host-only" ]] && exit 0

echo "== AVR build ($board)"
for tool in avr-gcc avr-size make; do
    command -v "$tool" >/dev/null || { echo "error: $tool not found: apt-get install gcc-avr avr-libc arduino-core-avr arduino-mk" >&2; exit 1; }
done
[[ -f "$boards_txt" ]] || { echo "error: $boards_txt missing: apt-get install arduino-core-avr" >&2; exit 1; }
mkdir -p "$here/build-$board-pad0"
log="$here/build-$board-pad0/make.log"
make -s -C "$here/touchwild_pad" PAD_ID=0 >"$log" 2>&1 || { cat "$log"; echo "error: AVR build failed (log above)" >&2; exit 1; }
elf="$(ls "$here"/build-$board-pad0/*.elf)"

max_flash="$(sed -n "s/^$board\.upload\.maximum_size=//p" "$boards_txt")"
max_ram="$(sed -n "s/^$board\.upload\.maximum_data_size=//p" "$boards_txt")"
read -r flash ram < <(avr-size -A "$elf" | awk '
    $1 == ".text" || $1 == ".data" { flash += $2 }
    $1 == ".data" || $1 == ".bss" || $1 == ".noinit" { ram += $2 }
    END { print flash + 0, ram + 0 }')
awk -v f="$flash" -v mf="$max_flash" -v r="$ram" -v mr="$max_ram" 'BEGIN {
    printf "flash: %d of %d bytes (%.1f%%)\n", f, mf, 100 * f / mf
    printf "ram:   %d of %d bytes (%.1f%%) static; the rest is stack\n", r, mr, 100 * r / mr }'
status=0
(( flash <= max_flash )) || { echo "error: flash use $flash > $max_flash bytes for $board" >&2; status=1; }
(( ram <= max_ram )) || { echo "error: static RAM use $ram > $max_ram bytes for $board" >&2; status=1; }
[[ $status == 0 ]] && echo "ok: firmware fits the ATmega32U4 ($board)"
exit $status
