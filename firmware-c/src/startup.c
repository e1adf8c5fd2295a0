/* startup.c: vector table and reset for both boards: copy .data, zero .bss, FPU on (M4F),
 * main; every fault ends the program with status 2 (never a hang). */
#include <stdint.h>

#include "board.h"

extern uint32_t _sidata, _sdata, _edata, _sbss, _ebss, _estack;
int main(void);
void board_fpu_on(void);

__attribute__((noreturn)) void reset_handler(void) {
  uint32_t *src = &_sidata;
  for (uint32_t *dst = &_sdata; dst < &_edata;) *dst++ = *src++;
  for (uint32_t *dst = &_sbss; dst < &_ebss;) *dst++ = 0;
  board_fpu_on();
  __asm volatile("dsb\n isb" ::: "memory");
  main();
  board_exit(0);
}

__attribute__((noreturn)) void fault_handler(void) { board_exit(2); }

__attribute__((section(".vectors"), used)) void (*const vectors[16])(void) = {
    (void (*)(void))(&_estack), reset_handler, fault_handler, fault_handler,
    fault_handler,              fault_handler, fault_handler, 0,
    0,                          0,             0,             fault_handler,
    fault_handler,              0,             fault_handler, fault_handler,
};
