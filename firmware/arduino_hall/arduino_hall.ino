/*
 * arduino_hall.ino - ARQ arm sensing on an Arduino Nano (ATmega328P, 16 MHz).
 *
 * Four A1302 ratiometric Hall sensors on A0..A3 (arms 1..4) are sampled at HALL_RATE_HZ
 * (1 kHz) and streamed as 18-byte binary frames (hall_protocol.h, docs/protocol.md) at
 * 1,000,000 baud, 8N1. Nothing else is ever written to the serial port.
 *
 * Timing (why it is built this way):
 * - Timer1 runs in CTC mode from the crystal (prescaler 8, 0.5 us ticks, TOP = 1999) and its
 *   compare-match B auto-triggers the arm-1 conversion in hardware. The ADC prescaler is reset
 *   by the trigger, so the arm-1 sampling instant has a fixed delay from the timer and no
 *   software jitter (interrupt latency does not enter it).
 * - Arms 2..4 are converted back to back from the ADC interrupt (13 ADC clocks = 104 us each at
 *   the 125 kHz ADC clock), so arm j is sampled about (j-1) x 104 us plus the interrupt latency
 *   after arm 1; docs/protocol.md gives the measured offsets.
 * - t_us is the Nano's clock at the arm-1 trigger: it advances by exactly HALL_US_PER_SAMPLE per
 *   sample because the trigger is the timer itself (micros() would only add 4 us quantization).
 *   seq counts samples, also those the main loop could not send, so the host sees every gap.
 * - OC1B (pin D10) toggles at each trigger: a scope on D10 shows the sampling clock (500 Hz
 *   square wave). The simavr test harness uses the same compare output to drive the ADC trigger,
 *   which simavr does not wire up itself.
 */
#include <avr/interrupt.h>
#include <avr/io.h>

#include "hall_protocol.h"

static const uint16_t TIMER1_TOP = (uint16_t)(F_CPU / 8UL / HALL_RATE_HZ - 1UL);  // 1999

// Written by the ISRs. The sample in progress:
static volatile uint8_t g_ch;              // channel being converted, 0..3
static volatile uint16_t g_work[HALL_N_CH];
static volatile uint16_t g_seq_next;       // sequence number of the next trigger
static volatile uint32_t g_clock_us;       // Nano clock at the last trigger
static volatile uint16_t g_work_seq;
static volatile uint32_t g_work_t_us;
// The completed sample handed to loop():
static volatile bool g_ready;
static volatile uint16_t g_out_seq;
static volatile uint32_t g_out_t_us;
static volatile uint16_t g_out_adc[HALL_N_CH];

// ADMUX for channel ch: AVcc reference (the A1302s are ratiometric to the same 5 V), right-adjusted.
static inline uint8_t admux_for(uint8_t ch) { return _BV(REFS0) | (ch & 0x07); }

// Timer1 compare B: the ADC has just been triggered in hardware for arm 1. Stamp the sample.
// Entering this ISR also clears OCF1B, which re-arms the auto-trigger edge for the next period.
ISR(TIMER1_COMPB_vect)
{
    g_clock_us += HALL_US_PER_SAMPLE;
    g_work_t_us = g_clock_us;
    g_work_seq = g_seq_next++;
}

ISR(ADC_vect)
{
    uint8_t ch = g_ch;
    g_work[ch] = ADC;  // reads ADCL then ADCH
    if (++ch < HALL_N_CH) {
        // Next arm now, by software start; the auto-trigger is off until arm 4 is done.
        ADMUX = admux_for(ch);
        ADCSRA = (ADCSRA & ~_BV(ADATE)) | _BV(ADSC);
        g_ch = ch;
        return;
    }
    // Sample complete: re-arm the hardware trigger on arm 1 and hand the sample to loop().
    ADMUX = admux_for(0);
    ADCSRA |= _BV(ADATE);
    g_ch = 0;
    for (uint8_t j = 0; j < HALL_N_CH; j++) g_out_adc[j] = g_work[j];
    g_out_seq = g_work_seq;
    g_out_t_us = g_work_t_us;
    g_ready = true;  // if loop() has not taken the previous one it is replaced; seq shows the gap
}

static void adc_start(void)
{
    DIDR0 = 0x0F;  // A0..A3: digital input buffers off (less noise and current on analog pins)
    ADMUX = admux_for(0);
    // Enable, prescaler 128 (125 kHz ADC clock, inside the 50-200 kHz full-resolution range).
    ADCSRA = _BV(ADEN) | _BV(ADPS2) | _BV(ADPS1) | _BV(ADPS0);
    // One throw-away conversion: the first after enabling takes 25 ADC clocks and settles the reference.
    ADCSRA |= _BV(ADSC);
    while (ADCSRA & _BV(ADSC)) {
    }
    (void)ADC;
    ADCSRB = _BV(ADTS2) | _BV(ADTS0);  // auto-trigger source: Timer/Counter1 Compare Match B
    ADCSRA |= _BV(ADIF);               // clear a stale flag (write one to clear)
    ADCSRA |= _BV(ADATE) | _BV(ADIE);
}

static void timer1_start(void)
{
    // Replace the Arduino core's PWM setup of Timer1: CTC with TOP = OCR1A, clk/8.
    TCCR1B = 0;
    TCCR1A = _BV(COM1B0);  // toggle OC1B (D10) on compare match B
    TCNT1 = 0;
    OCR1A = TIMER1_TOP;
    OCR1B = TIMER1_TOP;  // compare B at TOP: one trigger per period
    DDRB |= _BV(DDB2);   // D10 as output (scope probe of the sampling clock)
    TIFR1 = _BV(OCF1A) | _BV(OCF1B) | _BV(TOV1);
    TIMSK1 = _BV(OCIE1B);
    TCCR1B = _BV(WGM12) | _BV(CS11);
}

void setup()
{
    Serial.begin(HALL_BAUD);  // the core picks U2X, UBRR0 = 1: exactly 1 Mbaud at 16 MHz
    noInterrupts();
    g_ch = 0;
    g_seq_next = 0;
    g_clock_us = 0;
    g_ready = false;
    adc_start();
    timer1_start();
    interrupts();
}

void loop()
{
    if (!g_ready) return;
    uint16_t adc[HALL_N_CH];
    uint16_t seq;
    uint32_t t_us;
    noInterrupts();
    for (uint8_t j = 0; j < HALL_N_CH; j++) adc[j] = g_out_adc[j];
    seq = g_out_seq;
    t_us = g_out_t_us;
    g_ready = false;
    interrupts();
    uint8_t frame[HALL_FRAME_LEN];
    hall_encode(frame, seq, t_us, adc);
    // 18 bytes take 180 us at 1 Mbaud and fit the core's 64-byte TX buffer: this never blocks
    // for long; if the line were slower, seq would show the frames the ISR replaced.
    Serial.write(frame, HALL_FRAME_LEN);
}
