/* Linked after cortex-m-rt's link.x (see .cargo/config.toml): the statics (.data, .bss,
   .uninit) end at _stack_end, the stack grows down from _stack_start (the end of RAM).
   Refuse an image that leaves less than FW_MIN_STACK bytes (memory/<profile>.x) for it.
   The weight blob's own flash region (WEIGHTS in memory/<profile>.x) is read through
   _weights_start and _weights_end (src/model.rs); FLASH ends where it begins, so the linker
   refuses an image that would overlap it. */
ASSERT(_stack_start - _stack_end >= FW_MIN_STACK, "
ERROR(formica-firmware): the statics leave less than FW_MIN_STACK bytes of RAM for the stack;
the image does not fit this memory profile.");
_weights_start = ORIGIN(WEIGHTS);
_weights_end = ORIGIN(WEIGHTS) + LENGTH(WEIGHTS);
