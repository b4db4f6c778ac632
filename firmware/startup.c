/* Minimal Cortex-M startup for the vsagen firmware example (qemu mps2-an386 / mps2-an500).
 *
 * Reset_Handler: enable the FPU (CPACR), copy .data from flash, zero .bss, start
 * semihosting (initialise_monitor_handles) and call main(); exit() reports to qemu through
 * semihosting, which ends the emulation with main's return value. rdimon's crt0 is not
 * used (-nostartfiles): it asks the host for heap information and puts the stack in memory
 * these boards do not map. */
#include <stdint.h>
#include <stdlib.h>

extern uint32_t __etext, __data_start__, __data_end__, __bss_start__, __bss_end__, __StackTop;
extern int main(void);
extern void initialise_monitor_handles(void);

void Reset_Handler(void);
void Fault_Handler(void);

void _init(void);
void _fini(void);
void _init(void) {}
void _fini(void) {}

#define CPACR (*(volatile uint32_t*)0xE000ED88u)

void Reset_Handler(void) {
  uint32_t* src = &__etext;
  uint32_t* dst;
  CPACR |= 0xFu << 20; /* CP10, CP11: full access to the FPU */
  __asm__ volatile("dsb\n\tisb" ::: "memory");
  for (dst = &__data_start__; dst < &__data_end__;) *dst++ = *src++;
  for (dst = &__bss_start__; dst < &__bss_end__;) *dst++ = 0;
  initialise_monitor_handles();
  exit(main());
}

/* Any fault: leave qemu with a distinctive status instead of hanging. */
void Fault_Handler(void) { exit(99); }

__attribute__((section(".vectors"), used))
static void (*const vectors[16])(void) = {
  (void (*)(void))(&__StackTop), Reset_Handler,
  Fault_Handler, Fault_Handler, Fault_Handler, Fault_Handler, Fault_Handler, /* NMI .. UsageFault */
  0, 0, 0, 0, Fault_Handler, Fault_Handler, 0, Fault_Handler, Fault_Handler, /* SVC, DebugMon, PendSV, SysTick */
};

/* ---- measurement helpers for main.c (GNU C: inline assembly) ---- */
extern uint32_t __StackLimit;
#define STACK_PAINT 0xC0FFEE11u
static uint32_t* paint_top;

/* Fill the unused stack below the caller's frame (minus a 64-byte margin) with a pattern. */
void fw_stack_paint(void) {
  uint32_t* sp;
  uint32_t* p;
  __asm__ volatile("mov %0, sp" : "=r"(sp));
  paint_top = sp - 16;
  for (p = &__StackLimit; p < paint_top; ++p) *p = STACK_PAINT;
}

/* Bytes of stack used below the painted top since fw_stack_paint (the high-water mark). */
uint32_t fw_stack_used(void) {
  uint32_t* p = &__StackLimit;
  while (p < paint_top && *p == STACK_PAINT) ++p;
  return (uint32_t)((paint_top - p) * 4);
}

/* Exactly 2 * n + 1 instructions in the loop (subs, bne per iteration; mov out): the
 * calibration of SysTick ticks against instructions under qemu -icount. */
void fw_spin(uint32_t n) {
  __asm__ volatile("1: subs %0, %0, #1\n\tbne 1b" : "+r"(n) : : "cc");
}
