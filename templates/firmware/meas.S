/* meas.S -- the measured call and the calibration kernels (Thumb-2, ofmpc_gen.toolchain.qemu).
 *
 * void meas_call(struct meas *m)      (layout: bench.h)
 *   loads r0-r3 = m->a[0..3] (with -DBENCH_FP_ARG also d0 = m->fa: a function with one
 *   real argument besides four pointers, e.g. a scheduler's step(ws, y, r, omega, u); a
 *   float is in s0, the low half of d0), then
 *       ldr  r8, [APB timer0 VALUE]    p0   (coarse 32-bit timer, only to unwrap SysTick)
 *       ldr  r6, [SYST_CVR]            s0   <- interval start
 *       blx  m->fn
 *       ldr  r1, [SYST_CVR]            s1   <- interval end
 *       ldr  r2, [APB timer0 VALUE]    p1
 *   and stores s0, s1, the return value r0, the SP at the call, p0, p1.
 * Between the two SysTick loads there is always the same fixed code (blx, then the
 * second load), so the count of an empty function (meas_empty: one bx lr) gives the
 * overhead that ofmpc_gen.toolchain.emulate subtracts.
 *
 * void bench_sync(unsigned p)         (vernier mode, -icount shift=0,sleep=off)
 *   waits (WFI) for the SysTick interrupt: QEMU moves the virtual clock to the timer
 *   deadline, a SysTick tick edge, so the code after it runs at a fixed phase of the
 *   40 ns tick; then p NOPs (0 <= p < 40) shift that phase by p instructions.
 */
    .syntax unified
    .thumb
    .section .text.meas_call, "ax", %progbits
    .global meas_call
    .type   meas_call, %function
    .thumb_func
    .align  2
meas_call:
    push    {r4, r5, r6, r7, r8, lr}        @ 24 bytes: SP stays 8-byte aligned
    mov     r4, r0
    ldr     r5, =0xE000E018                 @ SYST_CVR
    ldr     r7, =0x40000004                 @ CMSDK APB timer 0 VALUE
    mov     r6, sp
    str     r6, [r4, #32]                   @ SP at the blx
    ldr     r0, [r4, #4]
    ldr     r1, [r4, #8]
    ldr     r2, [r4, #12]
    ldr     r3, [r4, #16]
#ifdef BENCH_FP_ARG
    vldr    d0, [r4, #44]                   @ the real argument (s0 / d0)
#endif
    ldr     r12, [r4, #0]
    ldr     r8, [r7]
    ldr     r6, [r5]
    blx     r12
    ldr     r1, [r5]
    ldr     r2, [r7]
    str     r6, [r4, #20]
    str     r1, [r4, #24]
    str     r0, [r4, #28]
    str     r8, [r4, #36]
    str     r2, [r4, #40]
    pop     {r4, r5, r6, r7, r8, pc}
    .ltorg
    .size   meas_call, . - meas_call

    .section .text.bench_sync, "ax", %progbits
    .p2align 2
    .global bench_sync
    .type   bench_sync, %function
    .thumb_func
bench_sync:
    adr     r2, 1f
    sub     r2, r2, r0, lsl #1              @ enter the sled p NOPs before its end
    orr     r2, r2, #1
    dsb
    wfi
    bx      r2
    .rept   40
    nop                                     @ 16-bit
    .endr
1:  bx      lr
    .size   bench_sync, . - bench_sync

    .global bench_systick
    .type   bench_systick, %function
    .thumb_func
bench_systick:
    bx      lr
    .size   bench_systick, . - bench_systick

/* The empty function: 1 instruction. */
    .section .text.meas_empty, "ax", %progbits
    .p2align 1
    .global meas_empty
    .type   meas_empty, %function
    .thumb_func
meas_empty:
    bx      lr
    .size   meas_empty, . - meas_empty

/* Calibration kernels, r0 = n >= 1 iterations; instruction counts in the comments
 * (the final bx lr included).  Mixed classes: ALU, load, IT block, FPU, and a
 * straight-line block longer than a QEMU translation block (512 instructions). */
    .section .text.cal_k2, "ax", %progbits
    .p2align 1
    .global cal_k2
    .type   cal_k2, %function
    .thumb_func
cal_k2:                                     @ 2 n + 1
1:  subs    r0, r0, #1
    bne     1b
    bx      lr
    .size   cal_k2, . - cal_k2

    .section .text.cal_k5, "ax", %progbits
    .p2align 1
    .global cal_k5
    .type   cal_k5, %function
    .thumb_func
cal_k5:                                     @ 5 n + 1
1:  adds    r1, r1, #3
    ldr     r2, [sp]
    eors    r2, r2, r1
    subs    r0, r0, #1
    bne     1b
    bx      lr
    .size   cal_k5, . - cal_k5

    .section .text.cal_it, "ax", %progbits
    .p2align 1
    .global cal_it
    .type   cal_it, %function
    .thumb_func
cal_it:                                     @ 6 n + 1 (IT and both conditional insns count)
1:  cmp     r0, #3
    ite     hi
    addhi   r1, r1, #1
    subls   r1, r1, #1
    subs    r0, r0, #1
    bne     1b
    bx      lr
    .size   cal_it, . - cal_it

    .section .text.cal_fp, "ax", %progbits
    .p2align 1
    .global cal_fp
    .type   cal_fp, %function
    .thumb_func
cal_fp:                                     @ 5 n + 1
    vmov.f32 s0, #1.0
    vmov.f32 s1, #2.0                       @ (2 set-up instructions: + 2)
1:  vmul.f32 s2, s0, s1
    vsqrt.f32 s2, s2
    vdiv.f32 s3, s2, s1
    subs    r0, r0, #1
    bne     1b
    bx      lr
    .size   cal_fp, . - cal_fp

    .section .text.cal_long, "ax", %progbits
    .p2align 1
    .global cal_long
    .type   cal_long, %function
    .thumb_func
cal_long:                                   @ 1003 n + 1
1:  .rept   1001
    adds    r1, r1, #1
    .endr
    subs    r0, r0, #1
    bne     1b
    bx      lr
    .size   cal_long, . - cal_long
