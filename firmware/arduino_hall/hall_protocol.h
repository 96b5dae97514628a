/*
 * hall_protocol.h - the ARQ Hall frame, byte for byte as companion/hall/codec.py decodes it.
 * Specification: docs/protocol.md. Test vectors: tests/data/hall_vectors.json.
 *
 *   offset size field
 *   0      2    sync 0xA5 0x5A
 *   2      2    seq   uint16 little-endian, +1 per sample, wraps
 *   4      4    t_us  uint32 little-endian, Nano clock [us] at the arm-1 sampling instant, wraps
 *   8      8    adc   4 x uint16 little-endian, arms 1..4 = A0..A3, 10-bit counts (top 6 bits 0)
 *   16     2    crc   CRC-16/IBM-3740 ("CCITT-FALSE": poly 0x1021, init 0xFFFF, no reflection,
 *                     xorout 0, check("123456789") = 0x29B1) of bytes 2..15, little-endian
 *
 * Pure C (no Arduino API), shared by the sketch and the vector test in tests/firmware/.
 */
#ifndef ARQ_HALL_PROTOCOL_H
#define ARQ_HALL_PROTOCOL_H

#include <stdint.h>

#define HALL_SYNC0 0xA5u
#define HALL_SYNC1 0x5Au
#define HALL_FRAME_LEN 18u
#define HALL_N_CH 4u
#define HALL_BAUD 1000000UL    /* exact at 16 MHz with U2X (UBRR = 1) */
#define HALL_RATE_HZ 1000UL    /* samples (frames) per second, all four channels per sample */
#define HALL_US_PER_SAMPLE (1000000UL / HALL_RATE_HZ)

#ifdef __AVR__
#include <util/crc16.h>
#define hall_crc16_update _crc_xmodem_update /* MSB-first poly 0x1021; init chosen by the caller */
#else
static inline uint16_t hall_crc16_update(uint16_t crc, uint8_t data)
{
    crc ^= (uint16_t)data << 8;
    for (uint8_t i = 0; i < 8; i++)
        crc = (crc & 0x8000u) ? (uint16_t)((crc << 1) ^ 0x1021u) : (uint16_t)(crc << 1);
    return crc;
}
#endif

/* CRC-16/IBM-3740 of n bytes. */
static inline uint16_t hall_crc16(const uint8_t *p, uint8_t n)
{
    uint16_t crc = 0xFFFFu;
    while (n--)
        crc = hall_crc16_update(crc, *p++);
    return crc;
}

/* Write one frame into out[HALL_FRAME_LEN]. Counts above 1023 are a caller bug; they are masked. */
static inline void hall_encode(uint8_t *out, uint16_t seq, uint32_t t_us, const uint16_t *adc)
{
    out[0] = HALL_SYNC0;
    out[1] = HALL_SYNC1;
    out[2] = (uint8_t)seq;
    out[3] = (uint8_t)(seq >> 8);
    out[4] = (uint8_t)t_us;
    out[5] = (uint8_t)(t_us >> 8);
    out[6] = (uint8_t)(t_us >> 16);
    out[7] = (uint8_t)(t_us >> 24);
    for (uint8_t j = 0; j < HALL_N_CH; j++) {
        uint16_t a = adc[j] & 0x03FFu;
        out[8 + 2 * j] = (uint8_t)a;
        out[9 + 2 * j] = (uint8_t)(a >> 8);
    }
    uint16_t crc = hall_crc16(out + 2, 14);
    out[16] = (uint8_t)crc;
    out[17] = (uint8_t)(crc >> 8);
}

#endif /* ARQ_HALL_PROTOCOL_H */
