/* board_nrf51.c: nRF51822 (QEMU microbit, Cortex-M0), UART0 at 0x40002000, polled. */
#include "board.h"
#include "semihost.h"

#define UART0 0x40002000u
#define REG(off) (*(volatile uint32_t *)(UART0 + (off)))
#define STARTRX REG(0x000)
#define STARTTX REG(0x008)
#define RXDRDY REG(0x108)
#define TXDRDY REG(0x11C)
#define ENABLE REG(0x500)
#define RXD REG(0x518)
#define TXD REG(0x51C)

void board_fpu_on(void) {}

void board_init(void) {
  ENABLE = 4;
  STARTTX = 1;
  STARTRX = 1;
}

uint8_t board_read(void) {
  while (!RXDRDY) {
  }
  RXDRDY = 0;
  return (uint8_t)RXD;
}

void board_write(const uint8_t *bytes, size_t n) {
  for (size_t i = 0; i < n; i++) {
    TXDRDY = 0;
    TXD = bytes[i];
    while (!TXDRDY) { /* QEMU sets it when its backend took the byte */
    }
  }
}

void board_exit(int status) { semihost_exit(status); }
