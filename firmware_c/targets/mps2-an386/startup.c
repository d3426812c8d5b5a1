/*
 * startup.c - vector table and reset handler of the mps2-an386 PIL firmware.
 *
 * Reset: enable the FPU (CPACR: CP10 and CP11 full access) before any floating-point instruction,
 * copy .data from its load address in the code memory, zero .bss, paint the stack reserve with
 * BOARD_STACK_PAINT (below the reset handler's own frame), then main. No heap: the linker script
 * defines no `end` symbol, so anything that pulls newlib's _sbrk / malloc fails to link (and the
 * Makefile checks the image with nm as well).
 */
#include <stdint.h>

#include "board.h"

int main(void);

/* Linker script symbols (link.ld). */
extern uint32_t __stack_bottom, __stack_top;
extern uint32_t __data_start, __data_end, __data_load;
extern uint32_t __bss_start, __bss_end;

/* global and kept: the naked Reset_Handler branches to it by name (also under -flto) */
void reset_c(void) __attribute__((noreturn, used, externally_visible));

/* Naked: no prologue, no compiler-generated code before the FPU is on. */
__attribute__((naked)) void Reset_Handler(void)
{
    __asm volatile(
        "ldr r0, =0xE000ED88\n"     /* SCB->CPACR */
        "ldr r1, [r0]\n"
        "orr r1, r1, #(0xF << 20)\n" /* CP10, CP11: full access */
        "str r1, [r0]\n"
        "dsb\n"
        "isb\n"
        "b reset_c\n");
}

void reset_c(void)
{
    uint32_t *src = &__data_load;
    uint32_t *dst;
    uint32_t *sp;
    for (dst = &__data_start; dst < &__data_end; ++dst, ++src) {
        *dst = *src;
    }
    for (dst = &__bss_start; dst < &__bss_end; ++dst) {
        *dst = 0u;
    }
    /* paint from the bottom of the reserve to 16 words below the current stack pointer */
    __asm volatile("mov %0, sp" : "=r"(sp));
    for (dst = &__stack_bottom; dst < sp - 16; ++dst) {
        *(volatile uint32_t *)dst = BOARD_STACK_PAINT;
    }
    (void)main();
    board_exit(0);
}

/* A fault or an unexpected interrupt is a firmware bug: end the emulation with status 1 (the
 * bridge sees QEMU exit) rather than hang. */
void Default_Handler(void)
{
    board_exit(0);
}

/* The core's 16 exception vectors (no external interrupt is enabled: UART0 is polled). Word 0 is
 * the initial stack pointer. */
__attribute__((section(".isr_vector"), used)) static const uintptr_t vectors[16] = {
    (uintptr_t)&__stack_top,
    (uintptr_t)Reset_Handler,
    (uintptr_t)Default_Handler, /* NMI */
    (uintptr_t)Default_Handler, /* HardFault */
    (uintptr_t)Default_Handler, /* MemManage */
    (uintptr_t)Default_Handler, /* BusFault */
    (uintptr_t)Default_Handler, /* UsageFault */
    0u, 0u, 0u, 0u,
    (uintptr_t)Default_Handler, /* SVCall */
    (uintptr_t)Default_Handler, /* DebugMonitor */
    0u,
    (uintptr_t)Default_Handler, /* PendSV */
    (uintptr_t)SysTick_Handler,
};
