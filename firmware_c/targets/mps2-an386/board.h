/*
 * board.h - the QEMU mps2-an386 board (ARM MPS2 FPGA image AN386: Cortex-M4 with FPU) as the
 * PIL firmware uses it: the memory map, the CMSDK APB UART0, SysTick, the painted stack and
 * the semihosting exit. Facts from QEMU 7.2 hw/arm/mps2.c, hw/char/cmsdk-apb-uart.c,
 * hw/timer/armv7m_systick.c:
 *
 * - code memory: ZBT SSRAM1, 4 MB at 0x00000000 (acts as the flash: QEMU loads the ELF there and
 *   the core reads the initial SP and the reset vector from its first two words);
 * - data memory: ZBT SSRAM2/3, 4 MB at 0x20000000;
 * - SYSCLK 25 MHz (the processor clock and the UARTs' PCLK);
 * - UART0: CMSDK APB UART at 0x40004000, a one-byte buffer each way. QEMU moves a byte to the
 *   host (-serial stdio) as soon as DATA is written and offers the next received byte only after
 *   DATA has been read: no baud-rate timing, no loss on either side (flow control by the
 *   emulator), so the firmware polls it (no UART interrupt).
 *
 * Everything here is free of floating point (the FPU is enabled by the reset handler before any
 * float code runs).
 */
#ifndef AUV_BOARD_H
#define AUV_BOARD_H

#include <stdint.h>

/** Processor clock of the mps2 boards in QEMU [Hz] (SYSCLK_FRQ); SysTick counts it. */
#define BOARD_SYSCLK_HZ 25000000u
/** SysTick interrupt rate [Hz]: the firmware's millisecond clock. */
#define BOARD_TICK_HZ 1000u
/** SysTick counts per millisecond (reload + 1) [ticks of 40 ns]. */
#define BOARD_TICKS_PER_MS (BOARD_SYSCLK_HZ / BOARD_TICK_HZ)

/** Pattern the reset handler paints over the stack reserve (the high-water mark is the first
 *  word from the bottom that no longer holds it). */
#define BOARD_STACK_PAINT 0xC0FFEE55u

/** Set up UART0 (TX and RX enabled, polled) and SysTick (1 kHz interrupt from the processor
 *  clock). Call once, first thing in main. */
void board_init(void);

/** Send one byte on UART0; waits while the transmit buffer is full. */
void uart_putc(uint8_t c);
/** Send n bytes on UART0. */
void uart_write(const uint8_t *buf, uint32_t n);
/** A received byte into *c: 1, or 0 when none is waiting. */
int uart_getc(uint8_t *c);
/** Wait until the last byte written has left the UART (QEMU has handed it to the host). */
void uart_flush(void);

/** Milliseconds since board_init (the SysTick interrupt count; wraps after 49.7 days). */
uint32_t board_ms(void);
/** A consistent time stamp: (ms, SysTick counts since that ms began) as one number of SysTick
 *  counts [40 ns] since board_init, modulo 2^32 (wraps after 171 s: use for differences). */
uint32_t board_ticks(void);

/** Bytes of the stack reserve ever used (the painted high-water mark) [bytes]. */
uint32_t board_stack_used(void);
/** Size of the stack reserve (linker script) [bytes]. */
uint32_t board_stack_size(void);

/** End the emulation: semihosting SYS_EXIT with ADP_Stopped_ApplicationExit (QEMU exits with
 *  status 0) when ok, ADP_Stopped_RunTimeErrorUnknown (status 1) otherwise. Never returns. */
void board_exit(int ok) __attribute__((noreturn));

/** Wait for the next interrupt (WFI): the next SysTick at the latest. */
void board_wait_tick(void);

/* Exception handlers of the vector table (startup.c). */
void Reset_Handler(void);
void Default_Handler(void);
void SysTick_Handler(void);

#endif /* AUV_BOARD_H */
