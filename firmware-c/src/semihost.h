/* semihost.h: semihosting exit for QEMU (both boards; the debugger's BKPT 0xAB protocol). */
#ifndef FORMICA_SEMIHOST_H
#define FORMICA_SEMIHOST_H
__attribute__((noreturn)) static inline void semihost_exit(int status) {
  /* SYS_EXIT (0x18) with ADP_Stopped_ApplicationExit (0x20026) or RunTimeErrorUnknown
   * (0x20023): QEMU exits with status 0 or 1 */
  register unsigned r0 __asm("r0") = 0x18;
  register unsigned r1 __asm("r1") = status == 0 ? 0x20026u : 0x20023u;
  __asm volatile("bkpt 0xab" : : "r"(r0), "r"(r1) : "memory");
  for (;;) {
  }
}
#endif
