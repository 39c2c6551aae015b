/* Safety and output logic of the pump driver. Pure: time and the ADC reading come in,
 * the pump duty and valve state come out. Every path that is not ARMED and fault-free
 * drives the safe state: pump off, valve vented. */
#ifndef CONTROL_H
#define CONTROL_H
#include <stdint.h>

enum ctl_state { CS_DISARMED = 0, CS_ARMED = 1, CS_FAULT = 2 };
enum ctl_valve { VALVE_CLOSED = 0, VALVE_VENT = 1 };
enum ctl_fault {
    F_LINK = 0x01,         /* no accepted frame within the armed timeout */
    F_OVERPRESSURE = 0x02, /* filtered pressure above the limit */
    F_ONTIME = 0x04,       /* pump ran continuously longer than the limit */
    F_SENSOR = 0x08,       /* pressure reading implausible */
    F_ESTOP = 0x10         /* e-stop commanded */
};

#define DUTY_FULL 1000u /* duty unit: permille */
#define ARM_TIMEOUT_MIN 50u
#define ARM_TIMEOUT_MAX 5000u
#define LIM_PRESSURE_MIN 500u
#define LIM_PRESSURE_MAX 40000u /* hard ceiling, below the sensor's 50 kPa full scale */
#define LIM_ONTIME_MIN 100u
#define LIM_ONTIME_MAX 60000u
#define SENSOR_BAD_TICKS 10u /* consecutive implausible samples before SENSOR latches */
/* After OVERPRESSURE, CLEAR is refused while the filtered pressure is at or above this
 * permille of the limit (REARM_FRACTION in worm_ros/pump_link/codec.py; a test compares). */
#define CLEAR_REARM_PERMILLE 900
/* Fault bits in the order "$E FAULT" names them (one event per newly latched bit). */
#define FAULT_BIT_COUNT 5

struct limits {
    uint16_t max_pressure_pa;
    uint16_t max_on_ms;
    uint16_t max_duty;
};
extern const struct limits ctl_default_limits;

struct control {
    uint8_t state;
    uint8_t faults;
    uint16_t duty;
    uint8_t valve;
    struct limits lim;
    uint16_t arm_timeout_ms;
    uint32_t last_feed_ms;
    uint32_t pump_on_since_ms;
    uint16_t target_pa; /* INFLATE's target in force, Pa (0: none): the pump stops there */
    int32_t pressure_pa; /* filtered */
    uint8_t have_pressure;
    uint8_t sensor_bad;
};

void ctl_init(struct control *c);
/* Back to the boot limits (HELLO); refused (PROTO_E_STATE) while armed. */
uint8_t ctl_default(struct control *c);
uint8_t ctl_arm(struct control *c, uint32_t now, uint16_t timeout_ms); /* proto_err */
void ctl_disarm(struct control *c);
uint8_t ctl_set(struct control *c, uint32_t now, uint16_t duty, uint8_t valve);
/* SET with the valve closed and a target (protocol version 2): the pump stops, the valve stays
 * closed, in the first tick whose filtered pressure is within half an ADC count of target_pa
 * or above it (at once if it already is). PROTO_E_RANGE unless duty is 1..the LIM duty and
 * target_pa 1..the LIM pressure. */
uint8_t ctl_inflate(struct control *c, uint32_t now, uint16_t duty, uint16_t target_pa);
uint8_t ctl_limits(struct control *c, const struct limits *l);
void ctl_estop(struct control *c);
uint8_t ctl_clear(struct control *c);
void ctl_feed(struct control *c, uint32_t now);
/* Runs every millisecond. Returns the fault bits raised by this call. */
uint8_t ctl_tick(struct control *c, uint32_t now, uint16_t adc_raw);
#endif
