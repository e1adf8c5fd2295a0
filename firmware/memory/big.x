/* Memory profile `big` (default): a part with 1 MiB flash and 192 KiB RAM, on QEMU's
   mps2-an386 (its flash alias at 0x0, SRAM at 0x2000_0000). The image takes the first
   896 KiB of flash, the weight blob its own last 128 KiB (WEIGHTS, written alone:
   firmware/run.sh loads it there with QEMU's -device loader). The linker refuses an image
   whose sections do not fit; budget.x also keeps FW_MIN_STACK bytes free for the stack. */
MEMORY
{
  FLASH   : ORIGIN = 0x00000000, LENGTH = 896K
  WEIGHTS : ORIGIN = 0x000E0000, LENGTH = 128K
  RAM     : ORIGIN = 0x20000000, LENGTH = 192K
}
FW_MIN_STACK = 8K;
