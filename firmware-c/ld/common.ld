/* common.ld: sections of both boards. The stack is what RAM leaves above .bss, growing down
 * from _estack to _stack_bottom (main.c paints it); MIN_STACK of it must remain. */
ENTRY(reset_handler)
MIN_STACK = 2048;
SECTIONS
{
  .text :
  {
    KEEP(*(.vectors))
    *(.text .text.*)
    *(.rodata .rodata.*)
    . = ALIGN(4);
  } > FLASH
  .ARM.exidx : { *(.ARM.exidx* .gnu.linkonce.armexidx.*) } > FLASH
  _sidata = LOADADDR(.data);
  .data : ALIGN(4)
  {
    _sdata = .;
    *(.data .data.*)
    . = ALIGN(4);
    _edata = .;
  } > RAM AT > FLASH
  .bss (NOLOAD) : ALIGN(8)
  {
    _sbss = .;
    *(.bss .bss.* COMMON)
    . = ALIGN(8);
    _ebss = .;
  } > RAM
  _stack_bottom = _ebss;
  _estack = ORIGIN(RAM) + LENGTH(RAM);
  ASSERT(_estack - _stack_bottom >= MIN_STACK, "less than MIN_STACK bytes left for the stack")
  /DISCARD/ : { *(.ARM.attributes.discard) }
}
