/* board.h: what main.c needs from a board: its UART, the weights' flash region, exit.
 * board_stm32f405.c (QEMU netduinoplus2, the Crazyflie 2.x's MCU) and board_nrf51.c
 * (QEMU microbit, Cortex-M0) implement it. */
#ifndef FORMICA_BOARD_H
#define FORMICA_BOARD_H
#include <stddef.h>
#include <stdint.h>

/* The weights' own flash sector (the linker script keeps the image out of it). */
#if defined(BOARD_STM32F405)
#define WEIGHTS_ADDR 0x080E0000u /* sector 11, the last 128 KiB */
#define WEIGHTS_BYTES (128u * 1024u)
#elif defined(BOARD_NRF51)
#define WEIGHTS_ADDR 0x00038000u /* the last 32 KiB of the 256 KiB flash */
#define WEIGHTS_BYTES (32u * 1024u)
#else
#error "define BOARD_STM32F405 or BOARD_NRF51"
#endif

void board_init(void);
/* Blocking read of one byte from the UART. */
uint8_t board_read(void);
void board_write(const uint8_t *bytes, size_t n);
/* Ends the program (QEMU: semihosting SYS_EXIT; status 0 success). */
__attribute__((noreturn)) void board_exit(int status);
#endif
