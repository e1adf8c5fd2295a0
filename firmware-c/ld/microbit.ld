/* microbit.ld: nRF51822 (Cortex-M0), 256 KiB flash, 16 KiB RAM. The last 32 KiB of flash
 * (0x38000) are the weights' own, never linked into (board.h WEIGHTS_ADDR). */
MEMORY
{
  FLASH (rx)   : ORIGIN = 0x00000000, LENGTH = 224K
  WEIGHTS (r)  : ORIGIN = 0x00038000, LENGTH = 32K
  RAM (rwx)    : ORIGIN = 0x20000000, LENGTH = 16K
}
INCLUDE common.ld
