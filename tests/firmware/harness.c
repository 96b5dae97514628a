/*
 * harness.c - run an AVR firmware (ATmega328P, 16 MHz) in libsimavr, feed ADC voltages, capture UART0.
 *
 * usage: harness ELF SECONDS OUTDIR [CH KIND PARAMS...]...
 *   CH    0..7 (ADC channel = Arduino A0..A7)
 *   KIND  const MV
 *         ramp  MV0 MV1 T0_S T1_S        (MV0 before T0, linear to MV1 at T1, MV1 after)
 *         sine  OFFSET_MV AMP_MV FREQ_HZ PHASE_DEG
 *   Time t [s] = CPU cycle / 16e6 since reset. Unlisted channels read 0 mV.
 *
 * Writes into OUTDIR (libsimavr prints its own chatter on stdout, so nothing of ours goes there):
 *   uart.bin         every byte the firmware sent on UART0
 *   uart_cycles.bin  uint64 little-endian per byte: CPU cycle at which simavr emitted it
 *   adc.csv          one line per conversion start: cycle channel millivolts
 *
 * Modelling notes (see NOTES.md):
 * - The ELF has no .mmcu section: MCU, clock and vcc/avcc/aref = 5000 mV are set here.
 * - The voltage of a channel is sampled when its conversion starts (sample-and-hold), from the
 *   ADC's conversion-start IRQ; simavr then converts floor(mV * 1023 / vref).
 * - simavr 1.6 implements only the free-running auto-trigger. The firmware uses the Timer1
 *   compare-match-B trigger with OC1B toggling; the harness connects Timer1's compare-B output IRQ
 *   to the ADC trigger input, which is the wire inside the real chip.
 * - Sleep is a no-op (simavr would otherwise sleep on the wall clock); UART stdio/poll-sleep off.
 */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <simavr/avr_adc.h>
#include <simavr/avr_timer.h>
#include <simavr/avr_uart.h>
#include <simavr/sim_avr.h>
#include <simavr/sim_elf.h>
#include <simavr/sim_irq.h>

#define F_CPU_HZ 16000000UL
#define N_CH 8

enum kind { K_NONE = 0, K_CONST, K_RAMP, K_SINE };
struct wave {
    enum kind kind;
    double p[4];
};

static struct wave g_wave[N_CH];
static avr_t *g_avr;
static avr_irq_t *g_adc_irq;  /* base of the ADC IRQs */
static FILE *g_uart, *g_uart_cycles, *g_adc_log;
static const double PI = 3.14159265358979323846;

static double wave_mv(const struct wave *w, double t)
{
    switch (w->kind) {
    case K_CONST:
        return w->p[0];
    case K_RAMP:
        if (t <= w->p[2]) return w->p[0];
        if (t >= w->p[3]) return w->p[1];
        return w->p[0] + (w->p[1] - w->p[0]) * (t - w->p[2]) / (w->p[3] - w->p[2]);
    case K_SINE:
        return w->p[0] + w->p[1] * sin(2.0 * PI * w->p[2] * t + w->p[3] * PI / 180.0);
    default:
        return 0.0;
    }
}

static void on_uart_byte(struct avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq;
    (void)param;
    uint8_t b = (uint8_t)value;
    uint64_t cyc = (uint64_t)g_avr->cycle;
    fwrite(&b, 1, 1, g_uart);
    fwrite(&cyc, sizeof cyc, 1, g_uart_cycles); /* x86-64: little-endian */
}

static void on_adc_start(struct avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq;
    (void)param;
    union {
        avr_adc_mux_t mux;
        uint32_t v;
    } e = {.v = value};
    if (e.mux.kind != ADC_MUX_SINGLE || e.mux.src >= N_CH) return;
    unsigned ch = e.mux.src;
    double t = (double)g_avr->cycle / (double)F_CPU_HZ;
    long mv = lround(wave_mv(&g_wave[ch], t));
    if (mv < 0) mv = 0;
    if (mv > 5000) mv = 5000;
    avr_raise_irq(g_adc_irq + ADC_IRQ_ADC0 + ch, (uint32_t)mv);
    fprintf(g_adc_log, "%llu %u %ld\n", (unsigned long long)g_avr->cycle, ch, mv);
}

static void on_timer1_compb(struct avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq;
    (void)value;
    (void)param;
    avr_raise_irq(g_adc_irq + ADC_IRQ_IN_TRIGGER, 1);
}

static void no_sleep(avr_t *avr, avr_cycle_count_t how_long)
{
    (void)avr;
    (void)how_long;
}

static int die(const char *msg, const char *arg)
{
    fprintf(stderr, "harness: %s%s%s\n", msg, arg ? ": " : "", arg ? arg : "");
    return 2;
}

static FILE *open_out(const char *dir, const char *name, const char *mode)
{
    char path[4096];
    snprintf(path, sizeof path, "%s/%s", dir, name);
    return fopen(path, mode);
}

int main(int argc, char **argv)
{
    if (argc < 4) return die("usage: harness ELF SECONDS OUTDIR [CH KIND PARAMS...]...", NULL);
    const char *elf = argv[1];
    double seconds = atof(argv[2]);
    const char *outdir = argv[3];
    if (!(seconds > 0.0)) return die("SECONDS must be > 0", argv[2]);

    for (int i = 4; i < argc;) {
        if (i + 2 >= argc) return die("incomplete channel spec at", argv[i]);
        int ch = atoi(argv[i]);
        if (ch < 0 || ch >= N_CH) return die("channel must be 0..7", argv[i]);
        const char *k = argv[i + 1];
        int np;
        struct wave w = {0};
        if (!strcmp(k, "const")) { w.kind = K_CONST; np = 1; }
        else if (!strcmp(k, "ramp")) { w.kind = K_RAMP; np = 4; }
        else if (!strcmp(k, "sine")) { w.kind = K_SINE; np = 4; }
        else return die("KIND must be const, ramp or sine", k);
        if (i + 2 + np > argc) return die("missing parameters for", k);
        for (int j = 0; j < np; j++) w.p[j] = atof(argv[i + 2 + j]);
        g_wave[ch] = w;
        i += 2 + np;
    }

    elf_firmware_t fw;
    memset(&fw, 0, sizeof fw);
    if (elf_read_firmware(elf, &fw) != 0) return die("cannot read ELF", elf);
    strcpy(fw.mmcu, "atmega328p");
    fw.frequency = F_CPU_HZ;
    fw.vcc = fw.avcc = fw.aref = 5000;

    g_avr = avr_make_mcu_by_name(fw.mmcu);
    if (!g_avr) return die("simavr has no core for", fw.mmcu);
    avr_init(g_avr);
    avr_load_firmware(g_avr, &fw);
    g_avr->frequency = F_CPU_HZ;
    g_avr->vcc = g_avr->avcc = g_avr->aref = 5000;
    g_avr->sleep = no_sleep;
    g_avr->log = LOG_ERROR;

    g_uart = open_out(outdir, "uart.bin", "wb");
    g_uart_cycles = open_out(outdir, "uart_cycles.bin", "wb");
    g_adc_log = open_out(outdir, "adc.csv", "w");
    if (!g_uart || !g_uart_cycles || !g_adc_log) return die("cannot write into OUTDIR", outdir);

    uint32_t flags = 0;
    avr_ioctl(g_avr, AVR_IOCTL_UART_GET_FLAGS('0'), &flags);
    flags &= ~(uint32_t)(AVR_UART_FLAG_STDIO | AVR_UART_FLAG_POLL_SLEEP);
    avr_ioctl(g_avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
    avr_irq_register_notify(avr_io_getirq(g_avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT), on_uart_byte, NULL);

    g_adc_irq = avr_io_getirq(g_avr, AVR_IOCTL_ADC_GETIRQ, 0);
    avr_irq_register_notify(g_adc_irq + ADC_IRQ_OUT_TRIGGER, on_adc_start, NULL);
    avr_irq_register_notify(avr_io_getirq(g_avr, AVR_IOCTL_TIMER_GETIRQ('1'), TIMER_IRQ_OUT_COMP + AVR_TIMER_COMPB),
                            on_timer1_compb, NULL);

    const avr_cycle_count_t end = (avr_cycle_count_t)(seconds * (double)F_CPU_HZ);
    int state = cpu_Running;
    while (g_avr->cycle < end) {
        state = avr_run(g_avr);
        if (state == cpu_Done || state == cpu_Crashed) break;
    }
    fclose(g_uart);
    fclose(g_uart_cycles);
    fclose(g_adc_log);
    if (state == cpu_Crashed) return die("firmware crashed in simavr", elf);
    return 0;
}
