#!/usr/bin/env bash
# Builds the C firmware for one machine: libformica.a for the machine's target (cargo, the root
# workspace, profile fw-c), then main.c against it with arm-none-eabi-gcc. Leaves
# firmware-c/build/<image>.elf and prints its path.
#   firmware-c/build.sh netduinoplus2|microbit|netduinoplus2-ids
# netduinoplus2-ids: the STM32F405 image of robots that know their ID (formica-c feature `ids`,
# main.c with FORMICA_IDS: formica_decide_id; T <= 64), its library in its own target dir.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/.." && pwd)"
image="${1:-netduinoplus2}"
target_dir="${CARGO_TARGET_DIR:-$root/target}"
features=panic-handler
case "$image" in
  netduinoplus2-ids)
    machine=netduinoplus2 features=panic-handler,ids target_dir="$target_dir/fw-c-ids"
    extra=(-DFORMICA_IDS -DCAPACITY=64 -DARENA_BYTES=7984) ;;
  *) machine="$image" extra=() ;;
esac
case "$machine" in
  netduinoplus2)
    triple=thumbv7em-none-eabihf
    cflags=(-mcpu=cortex-m4 -mthumb -mfloat-abi=hard -mfpu=fpv4-sp-d16 -DBOARD_STM32F405)
    [ ${#extra[@]} -gt 0 ] || extra=(-DCAPACITY=4096 -DARENA_BYTES=7872)
    board=board_stm32f405.c ;;
  microbit)
    triple=thumbv6m-none-eabi
    cflags=(-mcpu=cortex-m0 -mthumb -mfloat-abi=soft -DBOARD_NRF51 -DCAPACITY=64 -DARENA_BYTES=1920)
    extra=()
    board=board_nrf51.c ;;
  *) echo "unknown image $image (netduinoplus2, microbit or netduinoplus2-ids)" >&2; exit 2 ;;
esac
cargo build --quiet --profile fw-c --manifest-path "$root/Cargo.toml" -p formica-c --lib \
  --target "$triple" --no-default-features --features "$features" --target-dir "$target_dir" >&2
lib="$target_dir/$triple/fw-c/libformica.a"
mkdir -p "$here/build"
elf="$here/build/$image.elf"
arm-none-eabi-gcc "${cflags[@]}" "${extra[@]}" -std=c11 -Os -g -Wall -Wextra -Werror -ffreestanding \
  -ffunction-sections -fdata-sections -nostartfiles -nostdlib \
  -I "$root/formica-c/include" -I "$here/src" \
  "$here/src/startup.c" "$here/src/main.c" "$here/src/$board" "$lib" -lgcc \
  -Wl,-z,noexecstack -L "$here/ld" -T "$here/ld/$machine.ld" -Wl,--gc-sections -Wl,-Map="$here/build/$image.map" \
  -o "$elf"
echo "$elf"
