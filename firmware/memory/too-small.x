/* Not a profile: a 48 KiB-RAM part that the T = 4096 image (about 49 KiB of statics) must NOT
   fit. ci.sh links the big profile against it (FW_MEMORY) and expects the linker to refuse. */
MEMORY
{
  FLASH   : ORIGIN = 0x00000000, LENGTH = 896K
  WEIGHTS : ORIGIN = 0x000E0000, LENGTH = 128K
  RAM     : ORIGIN = 0x20000000, LENGTH = 48K
}
FW_MIN_STACK = 8K;
