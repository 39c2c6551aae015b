"""The pump board's pressure reading (worm_sim/sensor.py): the firmware's own arithmetic, checked
against firmware/src/control.c compiled here, and the twin's model of it, a 3 ms lag."""

from __future__ import annotations

import shutil
import subprocess

import numpy as np
import pytest

from tests.serial.board import ROOT
from worm_sim import Twin, load_scene
from worm_sim.sensor import (BOARD_TICK_S, COUNT_PA, READING_LAG_S, firmware_reading, lag_step,
                             lagged_step)

#: feeds ctl_tick one raw ADC count per line of stdin, one tick each, and prints the reading
HARNESS = r"""
#include <stdio.h>
#include "control.h"
int main(void)
{
    struct control c;
    unsigned raw, now = 0;
    ctl_init(&c);
    while (scanf("%u", &raw) == 1) {
        ctl_tick(&c, now++, (uint16_t)raw);
        printf("%ld\n", (long)c.pressure_pa);
    }
    return 0;
}
"""


def _ramp_and_settle() -> np.ndarray:
    """Gauge pressures [Pa] at 1 ms ticks: 0.2 s of a 15 kPa/s ramp, then a 50 ms settle."""
    t = np.arange(0.0, 0.25, BOARD_TICK_S)
    return np.where(t < 0.2, 15e3 * t, 3000.0 - 300.0 * (1.0 - np.exp(-(t - 0.2) / 0.01)))


def test_firmware_reading_is_control_c(tmp_path):
    if shutil.which("cc") is None:
        pytest.skip("no C compiler")
    exe = tmp_path / "reading"
    (tmp_path / "reading.c").write_text(HARNESS)
    firmware = ROOT / "firmware" / "src"
    subprocess.run(["cc", "-std=c99", "-O1", f"-I{firmware}", "-o", str(exe),
                    str(tmp_path / "reading.c"), str(firmware / "control.c")], check=True)
    pressure = _ramp_and_settle() + 1000.0        # above the sensor's lowest plausible count
    ratio = 0.04 + 0.000018 * pressure
    raw = np.floor(ratio * 1023 + 0.5).astype(int)
    done = subprocess.run([str(exe)], input="\n".join(map(str, raw)) + "\n", capture_output=True,
                          text=True, check=True, timeout=30)
    np.testing.assert_array_equal(firmware_reading(pressure), np.array(done.stdout.split(), float))


def test_the_lag_model_reads_as_the_firmware_does():
    """On a ramp the firmware reads 3 ms late (45 Pa at 15 kPa/s): the instantaneous pressure is
    that far off, the lagged one within the ADC's counts."""
    pressure = _ramp_and_settle()
    board = firmware_reading(pressure)
    lagged = np.zeros_like(pressure)
    for k in range(1, pressure.size):
        lagged[k] = lag_step(lagged[k - 1], pressure[k - 1], pressure[k], BOARD_TICK_S,
                             READING_LAG_S)
    ramp = slice(50, 200)
    assert np.mean(pressure[ramp] - board[ramp]) == pytest.approx(15e3 * READING_LAG_S, rel=0.3)
    assert np.sqrt(np.mean((lagged - board) ** 2)) < COUNT_PA / np.sqrt(12.0) + 3.0
    assert np.max(np.abs(lagged - board)) < COUNT_PA


def test_lagged_steps_are_the_twins_steps_and_a_lag_of_0_reads_the_pressure():
    scene = load_scene("flat")
    plain, stepped = Twin(scene), Twin(scene)
    reading = 0.0
    for _ in range(30):
        plain.step(0.01, 1.0, 0)
        reading = lagged_step(stepped, 0.01, 1.0, 0, reading, 0.0)
    assert stepped.state.pressure_pa == plain.state.pressure_pa == reading
    assert lag_step(10.0, 0.0, 100.0, 1e-3, 0.0) == 100.0
