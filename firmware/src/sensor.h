/* Pressure sensor transfer function (MPX5050-class, ratiometric, 0..50 kPa gauge):
 * Vout/Vs = 0.04 + 0.018 * P[kPa], read by a 10-bit ADC referenced to Vs.
 * Used by the firmware (raw -> Pa) and by the simulated plant (Pa -> raw). */
#ifndef SENSOR_H
#define SENSOR_H
#include <stdint.h>

#define SENSOR_RAW_FULL 1023
#define SENSOR_OFFSET_RATIO 0.04     /* Vout/Vs at 0 Pa */
#define SENSOR_RATIO_PER_PA 0.000018 /* d(Vout/Vs)/dP */
/* A reading outside [MIN, MAX] cannot come from a connected, powered sensor (open input,
 * short to ground or to supply): it is implausible. */
#define SENSOR_RAW_MIN 20
#define SENSOR_RAW_MAX 1003
/* Half of one ADC count of pressure, Pa: 10^6 / 1023 / 18 / 2 = 27.2, truncated. Readings
 * closer than a count cannot be told apart: one within half a count of a target is as near
 * to it as this sensor reads (INFLATE's cut-off, control.c). */
#define SENSOR_HALF_COUNT_PA 27

static inline int32_t sensor_raw_to_pa(uint16_t raw)
{
    return ((int32_t)raw * 1000000L / SENSOR_RAW_FULL - 40000L) / 18L;
}
#endif
