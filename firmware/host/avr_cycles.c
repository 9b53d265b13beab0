/* avr_cycles.c: cycle counts of generated functions on an ATmega2560 under simavr
 * (cycle-accurate), for the audit's method check (codegen/targets/avr/measure.py).
 * Timer1 runs at the CPU clock; its overflows are counted in an interrupt, so a reading is
 * a 32-bit cycle count. Each measured call is bracketed by two readings; the cost of the
 * bracket itself (an empty call) is subtracted. Results go out on UART0 as
 * "cycles <name> <cycles>" lines, then "done".
 *
 * Built with -DBENCH_H='"<header>"' naming a header that defines BENCH_RUN(), which times
 * calls with MEASURE(name, call) (codegen/targets/avr/measure.py writes it).
 */
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/sleep.h>
#include <stdint.h>

#include "avr_uart.h"

static volatile uint16_t overflows;

ISR(TIMER1_OVF_vect)
{
    overflows++;
}

static uint32_t now(void)
{
    const uint8_t sreg = SREG;
    uint16_t lo;
    uint16_t hi;
    cli();
    lo = TCNT1;
    hi = overflows;
    if ((TIFR1 & (1 << TOV1)) && lo < 0x8000u) {
        hi++;                  /* an overflow is pending: its interrupt has not counted it yet */
    }
    SREG = sreg;
    return ((uint32_t)hi << 16) | lo;
}

/* one line per measured call: "cycles <name> <cycles>" */
static void report(const char *name, uint32_t cycles)
{
    uart_puts("cycles ");
    uart_puts(name);
    uart_put(' ');
    uart_u32(cycles);
    uart_put('\n');
}

static uint32_t bracket;   /* the cost of two readings around an empty call */

__attribute__((noinline)) static void empty_call(void)
{
    __asm__ volatile("");
}

#define MEASURE(name, call)                                  \
    do {                                                     \
        uint32_t t0_ = now();                                \
        call;                                                \
        report((name), now() - t0_ - bracket);               \
    } while (0)

#include BENCH_H

int main(void)
{
    uint32_t t0;
    TCCR1A = 0;
    TCCR1B = (uint8_t)(1 << CS10);
    TIMSK1 = (uint8_t)(1 << TOIE1);
    UCSR0B = (uint8_t)(1 << TXEN0);
    sei();
    t0 = now();
    empty_call();
    bracket = now() - t0;
    BENCH_RUN();
    uart_puts("done\n");
    cli();
    sleep_cpu();      /* simavr ends the run: sleeping with interrupts off */
    for (;;) {
    }
}
