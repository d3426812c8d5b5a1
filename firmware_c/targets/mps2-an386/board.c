/*
 * board.c - UART0, SysTick, stack high-water mark and semihosting exit of the mps2-an386 board
 * (see board.h for the facts of QEMU 7.2 this relies on).
 */
#include <stdint.h>

#include "board.h"

#define REG32(addr) (*(volatile uint32_t *)(addr))

/* CMSDK APB UART0 */
#define UART0_BASE 0x40004000u
#define UART_DATA REG32(UART0_BASE + 0x00u)
#define UART_STATE REG32(UART0_BASE + 0x04u)
#define UART_CTRL REG32(UART0_BASE + 0x08u)
#define UART_INTSTATUS REG32(UART0_BASE + 0x0Cu)
#define UART_BAUDDIV REG32(UART0_BASE + 0x10u)
#define UART_STATE_TXFULL 0x1u
#define UART_STATE_RXFULL 0x2u
#define UART_STATE_OVERRUN 0xCu /* TX and RX overrun (write 1 to clear) */
#define UART_CTRL_TXEN 0x1u
#define UART_CTRL_RXEN 0x2u
/* 115200 Bd from the 25 MHz PCLK (QEMU ignores the rate but wants BAUDDIV >= 16) */
#define UART_BAUDDIV_115200 (BOARD_SYSCLK_HZ / 115200u)

/* SysTick and the SCB */
#define SYST_CSR REG32(0xE000E010u)
#define SYST_RVR REG32(0xE000E014u)
#define SYST_CVR REG32(0xE000E018u)
#define SYST_CSR_ENABLE 0x1u
#define SYST_CSR_TICKINT 0x2u
#define SYST_CSR_CLKSOURCE 0x4u /* the processor clock (25 MHz), not the 1 MHz reference */
#define SCB_ICSR REG32(0xE000ED04u)
#define SCB_ICSR_PENDSTSET (1u << 26)

/* semihosting (ARM "Semihosting for AArch32 and AArch64", BKPT 0xAB on M-profile) */
#define SYS_EXIT 0x18u
#define ADP_STOPPED_APPLICATION_EXIT 0x20026u
#define ADP_STOPPED_RUNTIME_ERROR_UNKNOWN 0x20023u

extern uint32_t __stack_bottom, __stack_top;

/* the millisecond count, written by the SysTick interrupt only */
static volatile uint32_t g_ms;

void SysTick_Handler(void)
{
    g_ms = g_ms + 1u;
}

void board_init(void)
{
    UART_BAUDDIV = UART_BAUDDIV_115200;
    UART_CTRL = UART_CTRL_TXEN | UART_CTRL_RXEN;
    SYST_RVR = BOARD_TICKS_PER_MS - 1u;
    SYST_CVR = 0u;
    SYST_CSR = SYST_CSR_ENABLE | SYST_CSR_TICKINT | SYST_CSR_CLKSOURCE;
}

void uart_putc(uint8_t c)
{
    while (UART_STATE & UART_STATE_TXFULL) {
    }
    UART_DATA = c;
}

void uart_write(const uint8_t *buf, uint32_t n)
{
    uint32_t i;
    for (i = 0; i < n; ++i) {
        uart_putc(buf[i]);
    }
}

int uart_getc(uint8_t *c)
{
    uint32_t st = UART_STATE;
    if (st & UART_STATE_OVERRUN) {
        UART_STATE = UART_STATE_OVERRUN; /* never expected under QEMU; clear it anyway */
    }
    if (!(st & UART_STATE_RXFULL)) {
        return 0;
    }
    *c = (uint8_t)(UART_DATA & 0xFFu);
    return 1;
}

void uart_flush(void)
{
    /* QEMU keeps TXFULL set until the host side has taken the byte */
    while (UART_STATE & UART_STATE_TXFULL) {
    }
}

uint32_t board_ms(void)
{
    return g_ms;
}

static uint32_t s_last_ticks; /* the last value board_ticks returned */

uint32_t board_ticks(void)
{
    uint32_t ms, cvr, t;
    for (;;) {
        ms = g_ms;
        cvr = SYST_CVR;
        /* the same millisecond before and after, and no wrap waiting for its interrupt */
        if (ms == g_ms && !(SCB_ICSR & SCB_ICSR_PENDSTSET)) {
            break;
        }
    }
    /* The counter runs RVR (24999), ..., 1, 0: the interrupt (ms + 1) comes as it reaches 0,
     * which it holds for one count before the reload. So 0 is the first count of the new
     * millisecond and RVR its second: elapsed = (RVR + 1 - cvr) mod (RVR + 1). */
    t = ms * BOARD_TICKS_PER_MS + (cvr == 0u ? 0u : BOARD_TICKS_PER_MS - cvr);
    /* Never backwards: under QEMU on host time (no -icount) the counter can be read already
     * reloaded before the timer has made the interrupt pending, which would read up to 1 ms
     * early and make a difference of two readings wrap. Then the last reading is held. */
    if ((int32_t)(t - s_last_ticks) < 0) {
        t = s_last_ticks;
    }
    s_last_ticks = t;
    return t;
}

uint32_t board_stack_used(void)
{
    const volatile uint32_t *p = &__stack_bottom;
    while (p < &__stack_top && *p == BOARD_STACK_PAINT) {
        ++p;
    }
    return (uint32_t)((uintptr_t)&__stack_top - (uintptr_t)p);
}

uint32_t board_stack_size(void)
{
    return (uint32_t)((uintptr_t)&__stack_top - (uintptr_t)&__stack_bottom);
}

void board_wait_tick(void)
{
    __asm volatile("wfi" ::: "memory");
}

void board_exit(int ok)
{
    register uint32_t r0 __asm("r0") = SYS_EXIT;
    register uint32_t r1 __asm("r1") =
        ok ? ADP_STOPPED_APPLICATION_EXIT : ADP_STOPPED_RUNTIME_ERROR_UNKNOWN;
    __asm volatile("bkpt 0xAB" : "+r"(r0) : "r"(r1) : "memory");
    for (;;) { /* not reached under QEMU with semihosting enabled */
    }
}
