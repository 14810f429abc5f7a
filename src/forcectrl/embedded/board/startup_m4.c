/* Minimal Cortex-M4F start-up for QEMU's mps2-an386: vector table, FPU on, newlib's _start
 * (rdimon.specs: semihosting for printf and exit). */
#include <stdint.h>

extern void _start(void);
extern uint32_t __stack_top;
void Reset_Handler(void);

void Default_Handler(void)
{
    for (;;) {
    }
}

__attribute__((section(".isr_vector"), used))
const void *const fc_vectors[16] = {
    &__stack_top, (const void *)Reset_Handler, (const void *)Default_Handler,
    (const void *)Default_Handler, (const void *)Default_Handler,
    (const void *)Default_Handler, (const void *)Default_Handler, 0, 0, 0, 0,
    (const void *)Default_Handler, (const void *)Default_Handler, 0,
    (const void *)Default_Handler, (const void *)Default_Handler};

void Reset_Handler(void)
{
    /* CPACR (0xE000ED88): full access to CP10/CP11, the FPU, before any float instruction */
    *(volatile uint32_t *)0xE000ED88u |= (0xFu << 20);
    __asm volatile("dsb\n\tisb");
    _start();
    for (;;) {
    }
}
