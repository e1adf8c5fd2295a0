/* Memory profile `small` (feature `small`, T <= 64): a part with 256 KiB flash and 64 KiB RAM.
   The linker refuses an image whose sections do not fit; budget.x also keeps FW_MIN_STACK
   bytes free for the stack. */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 256K
  RAM   : ORIGIN = 0x20000000, LENGTH = 64K
}
FW_MIN_STACK = 8K;
