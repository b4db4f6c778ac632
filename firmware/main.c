/* vsagen firmware example: call the generated control law on a recorded input sequence.
 *
 * fw_data.h (rendered by `vsagen.firmware` for one model and precision) holds the input
 * sequence as exact hexadecimal literals and one wrapper per function that calls the flat
 * API with a static work buffer ({MODEL}_SZ_WORK_MAX reals; one buffer per thread of control
 * would make concurrent calls safe, the generated code itself keeps no state).
 *
 * Output over semihosting, one line each, parsed by vsagen.firmware:
 *   calib <ticks> <instructions>            SysTick ticks for a known instruction count
 *   func <name> <steps> <reps> <ticks> <stack bytes>
 *   out <name> <step> <status> <bits>...    every output as its IEEE bit pattern in hex
 *   done
 *
 * Instruction count: under `qemu -icount shift=0` virtual time advances exactly 1 ns per
 * executed instruction, and SysTick (processor clock) counts virtual time, so ticks are a
 * deterministic linear function of instructions; the calib line gives the factor. */
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "fw_data.h"

#ifdef FW_HOST
/* host build (firmware/host.c instead of startup.c; tests/test_sanitizers.py runs it under
 * ASan+UBSan): no SysTick, the tick and stack figures read as 0, the outputs are the same */
static volatile uint32_t fw_systick[3];
#define SYST_CSR fw_systick[0]
#define SYST_RVR fw_systick[1]
#define SYST_CVR fw_systick[2]
#else
#define SYST_CSR (*(volatile uint32_t*)0xE000E010u)
#define SYST_RVR (*(volatile uint32_t*)0xE000E014u)
#define SYST_CVR (*(volatile uint32_t*)0xE000E018u)
#endif

void fw_stack_paint(void);
uint32_t fw_stack_used(void);
void fw_spin(uint32_t n);

static fw_real fw_out[FW_STEPS][FW_MAX_OUT];
static int fw_status[FW_STEPS];

static uint32_t ticks_since(uint32_t start) { return (start - SYST_CVR) & 0xFFFFFFu; }

static void print_bits(fw_real value) {
#if FW_REAL_BYTES == 8
  uint64_t bits;
  memcpy(&bits, &value, sizeof bits);
  printf(" %08lx%08lx", (unsigned long)(bits >> 32), (unsigned long)(bits & 0xFFFFFFFFu));
#else
  uint32_t bits;
  memcpy(&bits, &value, sizeof bits);
  printf(" %08lx", (unsigned long)bits);
#endif
}

int main(void) {
  uint32_t start, ticks, calib_short, calib_long;
  int f, step, rep, i;
  SYST_RVR = 0xFFFFFFu;
  SYST_CVR = 0;
  SYST_CSR = 5u; /* enable, processor clock, no interrupt */

  start = SYST_CVR;
  fw_spin(100000u);
  calib_short = ticks_since(start);
  start = SYST_CVR;
  fw_spin(1100000u);
  calib_long = ticks_since(start);
  printf("calib %lu %lu\n", (unsigned long)(calib_long - calib_short), 2000000ul);

  for (f = 0; f < FW_N_FUNCTIONS; ++f) {
    const struct fw_function* fn = &fw_functions[f];
    uint32_t stack;
    fw_stack_paint();
    start = SYST_CVR;
    for (rep = 0; rep < FW_REPS; ++rep) {
      for (step = 0; step < FW_STEPS; ++step) fw_status[step] = fn->call(step, fw_out[step]);
    }
    ticks = ticks_since(start);
    stack = fw_stack_used();
    printf("func %s %d %d %lu %lu\n", fn->name, FW_STEPS, FW_REPS, (unsigned long)ticks, (unsigned long)stack);
    for (step = 0; step < FW_STEPS; ++step) {
      printf("out %s %d %d", fn->name, step, fw_status[step]);
      for (i = 0; i < fn->n_out; ++i) print_bits(fw_out[step][i]);
      printf("\n");
    }
  }
  printf("done\n");
  return 0;
}
