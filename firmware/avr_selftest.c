/* 16-bit-int host check of the generated step (C28x data model: 16-bit int, no int
 * promotion to 32 bits): runs the vectors header's self-test on an ATmega2560 under
 * simavr and prints the failure count on UART0. Built by tests/test_codegen.py:
 *   avr-gcc -mmcu=atmega2560 -I<generated> -I<vectors dir> -DVECTORS_H='"x_vectors.h"' ...
 */
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/sleep.h>
#include <stdint.h>

#include VECTORS_H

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

int main(void)
{
    char digits[8];
    int16_t n = SELFTEST();
    int16_t k = 0;
    UCSR0B = (uint8_t)(1 << TXEN0);
    uart_puts("selftest failures=");
    if (n < 0) {
        uart_put('-');
        n = (int16_t)-n;
    }
    do {
        digits[k++] = (char)('0' + n % 10);
        n = (int16_t)(n / 10);
    } while (n > 0 && k < 7);
    while (k > 0) {
        uart_put(digits[--k]);
    }
    uart_puts("\n");
    cli();
    sleep_cpu();
    return 0;
}
