/* ATmega328P (Arduino Uno/Nano class, 16 MHz) hardware layer of the pump driver.
 *   pump MOSFET gate  OC1A = PB1 (D9), 20 kHz PWM; pulled down on the board
 *   vent valve        PD7 (D7), high = energized = closed; the valve is normally open,
 *                     so reset, power loss and a floating pin all vent
 *   pressure sensor   ADC0 = PC0 (A0), AVcc reference
 *   host link         USART0 115200 8N1 (U2X)
 *   tick              Timer0 CTC, 1 kHz; hardware watchdog 250 ms */
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/sleep.h>
#include <avr/wdt.h>
#include "app.h"

#define PWM_TOP 799u /* 16 MHz / (1 + 799) = 20 kHz */

static uint8_t mcusr_at_boot __attribute__((section(".noinit")));

/* Runs before main: keep the reset cause and stop a watchdog left running by a WDT reset. */
void early_init(void) __attribute__((naked, used, section(".init3")));
void early_init(void)
{
    mcusr_at_boot = MCUSR;
    MCUSR = 0;
    wdt_disable();
}

static volatile uint32_t ms;
ISR(TIMER0_COMPA_vect) { ms++; }

static uint32_t millis(void)
{
    uint8_t s = SREG;
    cli();
    uint32_t v = ms;
    SREG = s;
    return v;
}

#define RXN 64u
#define TXN 256u
static volatile uint8_t rxb[RXN], rxh, rxt;
static volatile uint8_t txb[TXN], txh, txt;

ISR(USART_RX_vect)
{
    uint8_t c = UDR0, n = (uint8_t)((rxh + 1u) % RXN);
    if (n != rxt) {
        rxb[rxh] = c;
        rxh = n;
    }
}

ISR(USART_UDRE_vect)
{
    if (txh == txt) {
        UCSR0B &= (uint8_t)~_BV(UDRIE0);
        return;
    }
    UDR0 = txb[txt];
    txt = (uint8_t)(txt + 1u); /* TXN = 256: wraps by itself */
}

static int uart_getc(void)
{
    if (rxh == rxt)
        return -1;
    uint8_t c = rxb[rxt];
    rxt = (uint8_t)((rxt + 1u) % RXN);
    return c;
}

/* Queues a whole line or none of it: telemetry is never allowed to block the loop. */
static void uart_tx(void *ctx, const char *line, uint8_t len)
{
    (void)ctx;
    uint8_t free_ = (uint8_t)(txt - txh - 1u);
    if (len > free_)
        return;
    for (uint8_t i = 0; i < len; i++)
        txb[(uint8_t)(txh + i)] = (uint8_t)line[i];
    txh = (uint8_t)(txh + len);
    UCSR0B |= _BV(UDRIE0);
}

static uint16_t adc_read(void)
{
    ADCSRA |= _BV(ADSC);
    while (ADCSRA & _BV(ADSC))
        ;
    return ADC;
}

static void apply(const struct control *c)
{
    if (c->duty == 0) {
        TCCR1A &= (uint8_t)~_BV(COM1A1); /* disconnect: a true zero, no 1-cycle spikes */
        PORTB &= (uint8_t)~_BV(PB1);
    } else {
        OCR1A = (uint16_t)((uint32_t)c->duty * (PWM_TOP + 1u) / DUTY_FULL);
        TCCR1A |= _BV(COM1A1);
    }
    if (c->valve == VALVE_CLOSED)
        PORTD |= _BV(PD7);
    else
        PORTD &= (uint8_t)~_BV(PD7);
}

static uint8_t reset_cause(uint8_t m)
{
    if (m & _BV(WDRF)) return RC_WDT;
    if (m & _BV(BORF)) return RC_BOR;
    if (m & _BV(EXTRF)) return RC_EXT;
    return RC_POR;
}

static struct app app;

int main(void)
{
    PORTB &= (uint8_t)~_BV(PB1);
    DDRB |= _BV(PB1);
    PORTD &= (uint8_t)~_BV(PD7);
    DDRD |= _BV(PD7);
    TCCR1A = _BV(WGM11); /* fast PWM, TOP = ICR1 (mode 14), output disconnected */
    TCCR1B = _BV(WGM13) | _BV(WGM12) | _BV(CS10);
    ICR1 = PWM_TOP;
    TCCR0A = _BV(WGM01); /* CTC, 16 MHz / 64 / 250 = 1 kHz */
    TCCR0B = _BV(CS01) | _BV(CS00);
    OCR0A = 249;
    TIMSK0 = _BV(OCIE0A);
    ADMUX = _BV(REFS0); /* AVcc, ADC0 */
    ADCSRA = _BV(ADEN) | _BV(ADPS2) | _BV(ADPS1) | _BV(ADPS0);
    UCSR0A = _BV(U2X0);
    UBRR0 = 16; /* 115200 at 16 MHz with U2X (2.1 % error, as every Arduino) */
    UCSR0B = _BV(RXEN0) | _BV(TXEN0) | _BV(RXCIE0);
    UCSR0C = _BV(UCSZ01) | _BV(UCSZ00);
    wdt_enable(WDTO_250MS);
    sei();
    app_init(&app, PROTO_VERSION, reset_cause(mcusr_at_boot), millis(), uart_tx, 0, 0);
    apply(&app.ctl);
    uint32_t last = millis();
    set_sleep_mode(SLEEP_MODE_IDLE);
    for (;;) {
        wdt_reset();
        int c;
        while ((c = uart_getc()) >= 0)
            app_rx(&app, (uint8_t)c, millis());
        uint32_t now = millis();
        if (now != last) {
            last = now;
            app_tick(&app, now, adc_read());
            apply(&app.ctl);
        }
        cli();
        if (rxh == rxt && millis() == last) {
            sleep_enable();
            sei();
            sleep_cpu(); /* the 1 kHz tick or a received byte wakes us */
            sleep_disable();
        }
        sei();
    }
}
