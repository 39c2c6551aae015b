# Pump-driver firmware: one set of sources (src/), built for the ATmega328P and for the host.
#   make deps            install the Debian packages below when missing (no-op otherwise)
#   make hex             build/wormpump.hex for the board (avr-gcc)
#   make emulator        build/wormpump-emu: the firmware on a pty with a simulated plant
#   make simavr-harness  build/wormpump-simavr: runs the .hex in simavr, UART0 on a pty
#   make test            C unit tests, plus every build the Python tests use
BUILD := build
SRC := src/proto.c src/control.c src/app.c
HDR := $(wildcard src/*.h)
HOST_CFLAGS := -std=c99 -O2 -g -Wall -Wextra -Werror -Isrc
AVR_CFLAGS := -std=gnu99 -mmcu=atmega328p -DF_CPU=16000000UL -Os -Wall -Wextra -Werror \
	-ffunction-sections -fdata-sections -Isrc
DEPS_STAMP := $(BUILD)/.deps

.PHONY: all deps hex emulator simavr-harness test clean
all: hex emulator simavr-harness

deps: $(DEPS_STAMP)
$(DEPS_STAMP): scripts/install-deps.sh
	sh scripts/install-deps.sh
	@mkdir -p $(BUILD) && touch $@

hex: $(BUILD)/wormpump.hex
emulator: $(BUILD)/wormpump-emu
simavr-harness: $(BUILD)/wormpump-simavr

$(BUILD)/wormpump.elf: avr/main.c $(SRC) $(HDR) | $(DEPS_STAMP)
	avr-gcc $(AVR_CFLAGS) -Wl,--gc-sections -o $@ avr/main.c $(SRC)
	avr-size $@

$(BUILD)/wormpump.hex: $(BUILD)/wormpump.elf
	avr-objcopy -O ihex -R .eeprom $< $@

EMU_SRC := host/emulator.c host/pty_port.c host/plant.c host/hostctl.c
$(BUILD)/wormpump-emu: $(EMU_SRC) $(SRC) $(HDR) $(wildcard host/*.h)
	@mkdir -p $(BUILD)
	$(CC) $(HOST_CFLAGS) -Ihost -o $@ $(EMU_SRC) $(SRC) -lm

SIM_SRC := host/harness.c host/pty_port.c host/plant.c host/hostctl.c
$(BUILD)/wormpump-simavr: $(SIM_SRC) $(wildcard host/*.h) src/sensor.h | $(DEPS_STAMP)
	$(CC) -std=gnu99 -O2 -g -Wall -Wextra -Isrc -Ihost $$(pkg-config --cflags simavr) \
		-o $@ $(SIM_SRC) $$(pkg-config --libs simavr) -lelf -lm -lpthread

$(BUILD)/test_%: test/test_%.c test/check.h $(SRC) $(HDR)
	@mkdir -p $(BUILD)
	$(CC) $(HOST_CFLAGS) -fsanitize=address,undefined -fno-sanitize-recover=all -Itest -o $@ $< $(SRC)

test: $(BUILD)/test_vectors $(BUILD)/test_control emulator hex simavr-harness
	$(BUILD)/test_vectors test/vectors.txt
	$(BUILD)/test_control

clean:
	rm -rf $(BUILD)
