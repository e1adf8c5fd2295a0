/* netduinoplus2.ld: STM32F405 (Crazyflie 2.x MCU). Flash sectors 0-10 hold the image; sector
 * 11 (0x080E0000, 128 KiB) is the weights' own, never linked into (board.h WEIGHTS_ADDR). */
MEMORY
{
  FLASH (rx)   : ORIGIN = 0x08000000, LENGTH = 896K
  WEIGHTS (r)  : ORIGIN = 0x080E0000, LENGTH = 128K
  RAM (rwx)    : ORIGIN = 0x20000000, LENGTH = 192K
}
INCLUDE common.ld
