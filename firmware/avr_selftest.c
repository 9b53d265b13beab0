/* 16-bit-int host check of the generated step (C28x data model: 16-bit int, no int
 * promotion to 32 bits): runs the vectors header's self-test on an ATmega2560 under
 * simavr and prints the failure count on UART0. Built by tests/test_codegen.py:
 *   avr-gcc -mmcu=atmega2560 -I<generated> -I<vectors dir> -DVECTORS_H='"x_vectors.h"' ...
 */
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/sleep.h>
#include <stdint.h>

#include "host/avr_uart.h"
#include VECTORS_H

int main(void)
{
    int16_t n = SELFTEST();
    UCSR0B = (uint8_t)(1 << TXEN0);
    uart_puts("selftest failures=");
    if (n < 0) {
        uart_put('-');
        n = (int16_t)-n;
    }
    uart_u32((uint32_t)n);
    uart_puts("\n");
    cli();
    sleep_cpu();
    return 0;
}
