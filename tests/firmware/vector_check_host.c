/*
 * vector_check_host.c - the portable (non-AVR) branch of hall_protocol.h on the build machine:
 * prints each shared test vector's frame in hex, one per line, then the CRC of "123456789".
 * hall_vectors.h is generated from tests/data/hall_vectors.json by the pytest fixture.
 */
#include <stdint.h>
#include <stdio.h>

#include "hall_protocol.h"
#include "hall_vectors.h"

struct vec {
    uint16_t seq;
    uint32_t t_us;
    uint16_t adc[4];
};
static const struct vec VECTORS[] = {HALL_VECTORS};

int main(void)
{
    uint8_t frame[HALL_FRAME_LEN];
    for (unsigned i = 0; i < sizeof VECTORS / sizeof VECTORS[0]; i++) {
        hall_encode(frame, VECTORS[i].seq, VECTORS[i].t_us, VECTORS[i].adc);
        for (unsigned k = 0; k < HALL_FRAME_LEN; k++) printf("%02x", frame[k]);
        printf("\n");
    }
    printf("%04x\n", hall_crc16((const uint8_t *)"123456789", 9));
    return 0;
}
