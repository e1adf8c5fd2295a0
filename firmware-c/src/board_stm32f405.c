/* board_stm32f405.c: STM32F405 (QEMU netduinoplus2; the Crazyflie 2.x's MCU), USART1 at
 * 0x40011000, polled. */
#include "board.h"
#include "semihost.h"

#define USART1 0x40011000u
#define SR (*(volatile uint32_t *)(USART1 + 0x00))
#define DR (*(volatile uint32_t *)(USART1 + 0x04))
#define CR1 (*(volatile uint32_t *)(USART1 + 0x0C))
#define SR_RXNE (1u << 5)
#define SR_TXE (1u << 7)
#define CR1_UE (1u << 13)
#define CR1_TE (1u << 3)
#define CR1_RE (1u << 2)
#define CPACR (*(volatile uint32_t *)0xE000ED88u)

void board_fpu_on(void) { CPACR |= 0xFu << 20; /* CP10, CP11: full access */ }

void board_init(void) { CR1 = CR1_UE | CR1_TE | CR1_RE; }

uint8_t board_read(void) {
  while (!(SR & SR_RXNE)) {
  }
  return (uint8_t)DR;
}

void board_write(const uint8_t *bytes, size_t n) {
  for (size_t i = 0; i < n; i++) {
    while (!(SR & SR_TXE)) { /* QEMU's writes are synchronous: TXE stays set */
    }
    DR = bytes[i];
  }
}

void board_exit(int status) { semihost_exit(status); }
