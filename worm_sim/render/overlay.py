"""The caption band over a rendered frame: time, cycle, gait phase, pressure against the target
(as a bar), and how far the front has moved; drawn with Pillow along the frame's top."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from PIL import Image, ImageDraw, ImageFont

#: Band colour of each gait phase (Phase names of ``worm_sim.gait``).
PHASE_RGB = {"IDLE": (120, 120, 120), "INFLATING": (230, 140, 30), "ELONGATED": (200, 60, 50),
             "DEFLATING": (50, 110, 200), "CONTRACTED": (40, 150, 80)}
BAND_RGB = (28, 30, 34)
TEXT_RGB = (245, 245, 245)
#: Band height as a fraction of the frame's height (at least MIN_BAND_PX).
BAND_FRACTION = 0.11
MIN_BAND_PX = 22


@dataclass(frozen=True)
class Caption:
    """What a frame shows in words: sim time [s], the cycle under way (1-based) of
    ``cycles``, the phase's name, pressure and target [Pa], front displacement [m]."""

    time_s: float
    cycle: int
    cycles: int
    phase: str
    pressure_pa: float
    target_pressure_pa: float
    front_displacement_m: float


def band_height_px(height: int) -> int:
    """Height [px] of the caption band of a ``height``-pixel frame."""
    return max(MIN_BAND_PX, round(BAND_FRACTION * height))


def draw_caption(frame: np.ndarray, caption: Caption) -> np.ndarray:
    """A copy of ``frame`` (H x W x 3, uint8) with ``caption`` in a band along its top."""
    image = Image.fromarray(frame)
    width = image.width
    band = band_height_px(image.height)
    draw = ImageDraw.Draw(image)
    draw.rectangle((0, 0, width, band), fill=BAND_RGB)
    font = ImageFont.load_default(size=max(9, int(band * 0.42)))
    pad = max(3, band // 6)
    phase_rgb = PHASE_RGB.get(caption.phase, PHASE_RGB["IDLE"])
    text = (f"t {caption.time_s:5.2f} s   cycle {caption.cycle}/{caption.cycles}   "
            f"front {caption.front_displacement_m * 1e3:+6.2f} mm")
    draw.text((pad, band / 2), text, fill=TEXT_RGB, font=font, anchor="lm")
    # the phase as a coloured label, then the pressure bar with the target as a tick
    bar_x1 = width - pad
    bar_x0 = bar_x1 - max(40, width // 5)
    label = f"{caption.pressure_pa * 1e-3:5.2f} kPa"
    label_w = draw.textlength(label, font=font)
    phase_w = draw.textlength(caption.phase, font=font) + 2 * pad
    phase_x0 = bar_x0 - label_w - phase_w - 3 * pad
    draw.rectangle((phase_x0, pad, phase_x0 + phase_w, band - pad), fill=phase_rgb)
    draw.text((phase_x0 + pad, band / 2), caption.phase, fill=TEXT_RGB, font=font, anchor="lm")
    draw.text((bar_x0 - pad, band / 2), label, fill=TEXT_RGB, font=font, anchor="rm")
    full_pa = 1.25 * caption.target_pressure_pa
    fill = min(1.0, max(0.0, caption.pressure_pa / full_pa)) if full_pa > 0 else 0.0
    top, bottom = band / 2 - band / 5, band / 2 + band / 5
    draw.rectangle((bar_x0, top, bar_x1, bottom), outline=TEXT_RGB)
    draw.rectangle((bar_x0, top, bar_x0 + fill * (bar_x1 - bar_x0), bottom), fill=phase_rgb)
    tick = bar_x0 + (bar_x1 - bar_x0) / 1.25
    draw.line((tick, top - 2, tick, bottom + 2), fill=TEXT_RGB, width=2)
    return np.asarray(image)
