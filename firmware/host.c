/* Host stand-ins for startup.c's helpers, for a host build of main.c with -DFW_HOST
 * (e.g. under -fsanitize=address,undefined): no stack painting, no calibration loop. */
#include <stdint.h>

void fw_stack_paint(void);
uint32_t fw_stack_used(void);
void fw_spin(uint32_t n);

void fw_stack_paint(void) {}

uint32_t fw_stack_used(void) { return 0; }

void fw_spin(uint32_t n) { (void)n; }
