/*
 * vector_check.c - AVR program: encode the shared test vectors with the firmware's hall_protocol.h
 * and send the frames on UART0 (1 Mbaud, U2X), then halt. The pytest fixture generates
 * hall_vectors.h (HALL_VECTORS: {seq, t_us, {adc x4}} rows) from tests/data/hall_vectors.json;
 * the test compares the captured bytes with the vectors' hex. Then the CRC string check value.
 */
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/sleep.h>
#include <stdint.h>

#include "hall_protocol.h"
#include "hall_vectors.h"

struct vec {
    uint16_t seq;
    uint32_t t_us;
    uint16_t adc[4];
};
static const struct vec VECTORS[] = {HALL_VECTORS};

static void tx(uint8_t b)
{
    while (!(UCSR0A & _BV(UDRE0))) {
    }
    UDR0 = b;
}

int main(void)
{
    UCSR0A = _BV(U2X0);
    UBRR0 = (uint16_t)(F_CPU / 8UL / HALL_BAUD - 1UL);
    UCSR0B = _BV(TXEN0);
    UCSR0C = _BV(UCSZ01) | _BV(UCSZ00);
    uint8_t frame[HALL_FRAME_LEN];
    for (uint8_t i = 0; i < sizeof VECTORS / sizeof VECTORS[0]; i++) {
        hall_encode(frame, VECTORS[i].seq, VECTORS[i].t_us, VECTORS[i].adc);
        for (uint8_t k = 0; k < HALL_FRAME_LEN; k++) tx(frame[k]);
    }
    static const uint8_t check[] = "123456789";
    uint16_t crc = hall_crc16(check, 9);
    tx((uint8_t)crc);
    tx((uint8_t)(crc >> 8));
    while (!(UCSR0A & _BV(TXC0))) {
    }
    cli();
    sleep_cpu(); /* sleeping with interrupts off: simavr stops (cpu_Done) */
    for (;;) {
    }
}
