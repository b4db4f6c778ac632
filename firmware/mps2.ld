/* Linker script for qemu's mps2-an386 (Cortex-M4) and mps2-an500 (Cortex-M7): code and
 * read-only data in ZBT SSRAM1 at 0x00000000 (the vector table must be there), data, bss
 * and the stack in SSRAM2/3 at 0x20000000. Both boards map 4 MB at each address; a real
 * part (e.g. STM32F4/H7) only needs different ORIGIN/LENGTH values. */
ENTRY(Reset_Handler)

MEMORY
{
  FLASH (rx)  : ORIGIN = 0x00000000, LENGTH = 4M
  RAM   (rwx) : ORIGIN = 0x20000000, LENGTH = 1M
}

STACK_SIZE = 0x10000; /* 64 KB, painted and measured by main.c */

SECTIONS
{
  .text :
  {
    KEEP(*(.vectors))
    *(.text*)
    *(.rodata*)
    . = ALIGN(4);
  } > FLASH

  .ARM.extab : { *(.ARM.extab* .gnu.linkonce.armextab.*) } > FLASH
  .ARM.exidx : { __exidx_start = .; *(.ARM.exidx* .gnu.linkonce.armexidx.*) __exidx_end = .; } > FLASH

  __etext = ALIGN(4);

  .data : AT (__etext)
  {
    __data_start__ = .;
    *(.data*)
    . = ALIGN(4);
    __data_end__ = .;
  } > RAM

  .bss (NOLOAD) :
  {
    __bss_start__ = .;
    *(.bss*)
    *(COMMON)
    . = ALIGN(8);
    __bss_end__ = .;
  } > RAM

  /* newlib's sbrk grows the heap from `end`; the generated code never uses it, stdio may */
  .heap (NOLOAD) :
  {
    end = .;
    __end__ = .;
    . += 0x10000;
    __HeapLimit = .;
  } > RAM

  .stack (NOLOAD) :
  {
    . = ALIGN(8);
    __StackLimit = .;
    . += STACK_SIZE;
    __StackTop = .;
  } > RAM
}
