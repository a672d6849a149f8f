
#include <stddef.h>
extern unsigned int __bss_start__, __bss_end__, __stack_top, __data_start__, __data_end__,
    __data_load__;
int main(void);
void *memcpy(void *d, const void *s, size_t n) {
    if ((((unsigned int)d | (unsigned int)s | n) & 3u) == 0) {
        volatile unsigned int *a = d; const unsigned int *b = s; n >>= 2; while (n--) *a++ = *b++;
    } else {
        volatile unsigned char *a = d; const unsigned char *b = s; while (n--) *a++ = *b++;
    }
    return d; }
void *memset(void *d, int c, size_t n) {
    if (((((unsigned int)d) | n) & 3u) == 0) {
        volatile unsigned int *a = d; unsigned int w = (unsigned char)c * 0x01010101u; n >>= 2;
        while (n--) *a++ = w;
    } else {
        volatile unsigned char *a = d; while (n--) *a++ = (unsigned char)c;
    }
    return d; }
static int semi(int op, const void *arg) {
    register int r0 __asm__("r0") = op; register const void *r1 __asm__("r1") = arg;
    __asm__ volatile("bkpt 0xAB" : "+r"(r0) : "r"(r1) : "memory");
    return r0;
}
void emit(const char *s) { semi(0x04, s); }
static void stop(int code) {
    static unsigned int blk[2]; blk[0] = 0x20026u; blk[1] = (unsigned int)code;
    semi(0x20, blk); for (;;) {} }
void reset_handler(void) {
    volatile unsigned int *p; unsigned int *s;
    *(volatile unsigned int *)0xE000ED88u |= (0xFu << 20);   /* enable the FPU */
    __asm__ volatile("dsb\n isb");
    for (p = &__data_start__, s = &__data_load__; p < &__data_end__; p++, s++) *p = *s;
    for (p = &__bss_start__; p < &__bss_end__; p++) *p = 0;
    stop(main());
}
static void fault(void) { emit("fault\n"); stop(99); }
__attribute__((section(".vectors"), used)) static const void *vectors[16] = {
    &__stack_top, (void *)reset_handler, (void *)fault, (void *)fault, (void *)fault,
    (void *)fault, (void *)fault};
