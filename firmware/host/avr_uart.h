/* avr_uart.h: text out on an ATmega2560's UART0, which simavr prints: the host-side AVR
 * programs' only output (firmware/avr_selftest.c, firmware/host/avr_cycles.c). */
#ifndef PEC_AVR_UART_H
#define PEC_AVR_UART_H

#include <avr/io.h>
#include <stdint.h>

static void uart_put(char c)
{
    while (!(UCSR0A & (1 << UDRE0))) {
    }
    UDR0 = (uint8_t)c;
}

static void uart_puts(const char *s)
{
    while (*s) {
        uart_put(*s++);
    }
}

/* the decimal digits of v */
static void uart_u32(uint32_t v)
{
    char digits[11];
    int8_t k = 0;
    do {
        digits[k++] = (char)('0' + (char)(v % 10u));
        v /= 10u;
    } while (v != 0u);
    while (k > 0) {
        uart_put(digits[--k]);
    }
}

#endif /* PEC_AVR_UART_H */
