/* link.ld - the mps2-an386 PIL firmware (QEMU 7.2 hw/arm/mps2.c memory map).
 *
 * FLASH: ZBT SSRAM1 at 0x00000000 (the code memory; the vector table at its start),
 * RAM: ZBT SSRAM2/3 at 0x20000000. Both are 4 MB; the firmware's budget (flash < 64 KiB with the
 * MAVLink library, static RAM < 16 KiB with the stack reserve) is checked by make pil-report,
 * tools/bench_pil.py and tests/test_pil_firmware.py, not by the region lengths.
 *
 * RAM layout: the stack reserve first (it grows down towards 0x20000000: an overflow faults on
 * the unmapped memory below instead of overwriting .data / .bss), then .data, then .bss. No heap:
 * no `end` / `_end` symbol is defined, so newlib's _sbrk (malloc) cannot be linked in. */

MEMORY
{
    FLASH (rx)  : ORIGIN = 0x00000000, LENGTH = 4M
    RAM   (rwx) : ORIGIN = 0x20000000, LENGTH = 4M
}

/* bytes; the worst chain is about 1.1 KiB (make pil-report), the painted high-water mark is
 * reported by the firmware */
STACK_SIZE = DEFINED(STACK_SIZE) ? STACK_SIZE : 4096;

ENTRY(Reset_Handler)

SECTIONS
{
    .isr_vector : ALIGN(4)
    {
        KEEP(*(.isr_vector))
    } > FLASH

    .text : ALIGN(4)
    {
        *(.text .text.*)
        *(.rodata .rodata.*)
        . = ALIGN(4);
    } > FLASH

    .ARM.extab : { *(.ARM.extab* .gnu.linkonce.armextab.*) } > FLASH
    .ARM.exidx :
    {
        __exidx_start = .;
        *(.ARM.exidx* .gnu.linkonce.armexidx.*)
        __exidx_end = .;
    } > FLASH

    .stack (NOLOAD) : ALIGN(8)
    {
        __stack_bottom = .;
        . += STACK_SIZE;
        . = ALIGN(8);
        __stack_top = .;
    } > RAM

    .data : ALIGN(4)
    {
        __data_start = .;
        *(.data .data.*)
        . = ALIGN(4);
        __data_end = .;
    } > RAM AT > FLASH
    __data_load = LOADADDR(.data);

    .bss (NOLOAD) : ALIGN(4)
    {
        __bss_start = .;
        *(.bss .bss.*)
        *(COMMON)
        . = ALIGN(4);
        __bss_end = .;
    } > RAM

}
