/* Runs the real firmware image (build/wormpump.hex) in simavr's ATmega328P, in real time:
 * UART0 bridged to a pty, ADC0 fed from the simulated chamber, the pump (PB1, PWM) and
 * valve (PD7) pins read back and driving the chamber.
 *
 *   wormpump-simavr --hex FILE --link PATH [options: see hostctl.h]
 *
 * Same stdin control and stdout events as the host emulator (hostctl.h), except that
 * there are no EXEC lines and no RESET line for the MCU's own watchdog resets: the
 * firmware's state is only seen through its pins and its serial output here. */
#define _POSIX_C_SOURCE 200809L
#include <poll.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include "avr_adc.h"
#include "avr_ioport.h"
#include "avr_uart.h"
#include "sim_avr.h"
#include "sim_hex.h"
#include "hostctl.h"
#include "plant.h"
#include "pty_port.h"

#define F_CPU 16000000u
#define VCC_MV 5000.0
#define MCUSR_ADDR 0x54 /* data-space address of MCUSR */
#define TCCR1A_ADDR 0x80 /* Timer1 registers in data space */
#define COM1A1_BIT 7
#define ICR1_ADDR 0x86
#define OCR1A_ADDR 0x88

static struct {
    avr_t *avr;
    struct pty_port port;
    struct plant plant;
    avr_irq_t *uart_in, *adc0;
    int xon;
    int powered, running;
    double reset_at, boot_s;
    uint8_t mcusr;
    int pump_pin; /* PB1 as the port drives it */
    int valve_pin;
} h;

static void on_uart_out(avr_irq_t *irq, uint32_t value, void *p)
{
    (void)irq, (void)p;
    uint8_t c = (uint8_t)value;
    pty_write(&h.port, &c, 1);
}

static void on_xon(avr_irq_t *irq, uint32_t value, void *p) { (void)irq, (void)value, (void)p; h.xon = 1; }
static void on_xoff(avr_irq_t *irq, uint32_t value, void *p) { (void)irq, (void)value, (void)p; h.xon = 0; }

static void on_pump_pin(avr_irq_t *irq, uint32_t value, void *p)
{
    (void)irq, (void)p;
    h.pump_pin = value != 0;
}

static void on_valve_pin(avr_irq_t *irq, uint32_t value, void *p)
{
    (void)irq, (void)p;
    h.valve_pin = value != 0;
}

static double pump_duty(void)
{
    if (!h.running)
        return 0.0;
    if (!(h.avr->data[TCCR1A_ADDR] & (1u << COM1A1_BIT)))
        return h.pump_pin ? 1.0 : 0.0; /* the port drives the pin */
    /* Timer1 drives PB1 (fast PWM, TOP = ICR1, clear on compare): duty = OCR1A / (TOP + 1).
     * simavr 1.6 does not toggle the pin for this mode, so the waveform is read from the
     * timer's registers. */
    const uint8_t *d = h.avr->data;
    double top = (double)(d[ICR1_ADDR] | d[ICR1_ADDR + 1] << 8) + 1.0;
    double duty = (double)(d[OCR1A_ADDR] | d[OCR1A_ADDR + 1] << 8) / top;
    return duty > 1.0 ? 1.0 : duty;
}

static int vent(void)
{
    return !h.running || !h.valve_pin; /* normally-open valve: energized (high) = closed */
}

static void reset(uint8_t mcusr_bit, const char *name, double now)
{
    h.running = 0;
    h.mcusr = mcusr_bit;
    h.reset_at = now;
    h.pump_pin = h.valve_pin = 0;
    printf("RESET %s\n", name);
    fflush(stdout);
}

static void start(double now)
{
    avr_reset(h.avr);
    h.avr->data[MCUSR_ADDR] = h.mcusr;
    h.running = 1;
    h.reset_at = now;
}

static void plug(const char *link, double now)
{
    if (pty_plug(&h.port, link)) {
        perror("pty");
        exit(1);
    }
    h.powered = 1;
    reset(0x01, "POR", now); /* PORF */
    printf("READY %s\n", h.port.slave);
    fflush(stdout);
}

/* A firmware stuck in a loop: the main loop jumps to an endless "rjmp ." at the end of the
 * flash. Interrupts still run; nothing kicks the watchdog any more, which must reset the MCU. */
static void hang(void)
{
    if (!h.running)
        return;
    uint32_t at = h.avr->flashend - 1u;
    h.avr->flash[at] = 0xFF; /* rjmp .-2 = 0xCFFF, little-endian */
    h.avr->flash[at + 1] = 0xCF;
    h.avr->pc = at;
    printf("DONE hang\n");
    fflush(stdout);
}

static void no_sleep(avr_t *avr, avr_cycle_count_t how_long)
{
    (void)avr, (void)how_long; /* pacing is done against the wall clock in main() */
}

static void load_hex(const char *path)
{
    ihex_chunk_p chunks = NULL;
    int n = read_ihex_chunks(path, &chunks);
    if (n <= 0) {
        fprintf(stderr, "cannot read %s\n", path);
        exit(1);
    }
    for (int i = 0; i < n; i++)
        if (chunks[i].baseaddr + chunks[i].size <= h.avr->flashend + 1u)
            avr_loadcode(h.avr, chunks[i].data, chunks[i].size, chunks[i].baseaddr);
    free_ihex_chunks(chunks);
}

int main(int argc, char **argv)
{
    struct host_opts opts;
    plant_init(&h.plant);
    host_parse_args(argc, argv, 1, &opts, &h.plant);
    const char *link = opts.link;
    h.boot_s = opts.boot_s;
    signal(SIGPIPE, SIG_IGN);
    h.avr = avr_make_mcu_by_name("atmega328p");
    if (!h.avr || avr_init(h.avr)) {
        fprintf(stderr, "simavr: no atmega328p\n");
        return 1;
    }
    h.avr->frequency = F_CPU;
    h.avr->vcc = h.avr->avcc = h.avr->aref = (uint32_t)VCC_MV;
    h.avr->sleep = no_sleep;
    h.avr->log = 0;
    load_hex(opts.hex);
    uint32_t flags = 0;
    avr_ioctl(h.avr, AVR_IOCTL_UART_GET_FLAGS('0'), &flags);
    flags &= ~(uint32_t)AVR_UART_FLAG_STDIO;
    avr_ioctl(h.avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
    h.uart_in = avr_io_getirq(h.avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT);
    avr_irq_register_notify(avr_io_getirq(h.avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT), on_uart_out, NULL);
    avr_irq_register_notify(avr_io_getirq(h.avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XON), on_xon, NULL);
    avr_irq_register_notify(avr_io_getirq(h.avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XOFF), on_xoff, NULL);
    h.adc0 = avr_io_getirq(h.avr, AVR_IOCTL_ADC_GETIRQ, ADC_IRQ_ADC0);
    avr_irq_register_notify(avr_io_getirq(h.avr, AVR_IOCTL_IOPORT_GETIRQ('B'), 1), on_pump_pin, NULL);
    avr_irq_register_notify(avr_io_getirq(h.avr, AVR_IOCTL_IOPORT_GETIRQ('D'), 7), on_valve_pin, NULL);
    h.xon = 1;

    double now = host_now_s(), next_ms = now;
    plug(link, now);
    for (;;) {
        now = host_now_s();
        switch (hostctl_poll(&h.plant)) {
        case HC_UNPLUG:
            pty_unplug(&h.port);
            h.powered = h.running = 0;
            printf("UNPLUGGED\n");
            fflush(stdout);
            break;
        case HC_REPLUG:
            if (!h.powered)
                plug(link, now);
            break;
        case HC_RESET: reset(0x02, "EXT", now); break; /* EXTRF */
        case HC_HANG:
            hang();
            break;
        case HC_STATUS:
            printf("STATUS t=%u duty=%.3f vent=%d pressure=%.1f peak=%.1f connected=%d running=%d\n",
                   (unsigned)((now - h.reset_at) * 1000.0), pump_duty(), vent(), h.plant.pressure_pa,
                   h.plant.peak_pa, h.port.connected, h.running);
            fflush(stdout);
            break;
        default: break;
        }
        if (pty_poll_change(&h.port) > 0 && opts.reset_on_open && h.powered)
            reset(0x02, "EXT", now);
        if (h.powered && !h.running && now - h.reset_at >= h.boot_s)
            start(now);
        if (now - next_ms > 0.05)
            next_ms = now - 0.05;
        while (next_ms <= now) {
            /* One millisecond of plant, ADC and MCU, then the UART bytes that arrived. */
            plant_step(&h.plant, 0.001, pump_duty(), vent());
            if (h.running) {
                avr_raise_irq(h.adc0, (uint32_t)plant_adc_mv(&h.plant, VCC_MV));
                avr_cycle_count_t end = h.avr->cycle + F_CPU / 1000u;
                while (h.avr->cycle < end) {
                    int st = avr_run(h.avr);
                    if (st == cpu_Done || st == cpu_Crashed) {
                        printf("CRASHED\n");
                        fflush(stdout);
                        return 1;
                    }
                }
                uint8_t c;
                while (h.xon && pty_read(&h.port, &c, 1) == 1)
                    avr_raise_irq(h.uart_in, c);
            } else {
                uint8_t drop[256]; /* held in reset: received bytes are lost */
                while (pty_read(&h.port, drop, sizeof drop) > 0)
                    ;
            }
            next_ms += 0.001;
        }
        struct pollfd pf[1] = {{hostctl_fd(), POLLIN, 0}};
        int wait_ms = (int)((next_ms - host_now_s()) * 1000.0);
        poll(pf, 1, wait_ms < 0 ? 0 : wait_ms);
    }
}
