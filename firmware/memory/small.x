/* Memory profile `small` (feature `small`, T <= 64): a part with 256 KiB flash and 64 KiB RAM.
   The image takes the first 192 KiB of flash, the weight blob its own last 64 KiB (WEIGHTS,
   written alone: firmware/run.sh loads it there with QEMU's -device loader). The linker
   refuses an image whose sections do not fit; budget.x also keeps FW_MIN_STACK bytes free
   for the stack. */
MEMORY
{
  FLASH   : ORIGIN = 0x00000000, LENGTH = 192K
  WEIGHTS : ORIGIN = 0x00030000, LENGTH = 64K
  RAM     : ORIGIN = 0x20000000, LENGTH = 64K
}
FW_MIN_STACK = 8K;
