/* Memory profile `big` (default): a part with 1 MiB flash and 192 KiB RAM, on QEMU's
   mps2-an386 (its flash alias at 0x0, SRAM at 0x2000_0000). The linker refuses an image whose
   sections do not fit; budget.x also keeps FW_MIN_STACK bytes free for the stack. */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 1024K
  RAM   : ORIGIN = 0x20000000, LENGTH = 192K
}
FW_MIN_STACK = 8K;
