# simboard: the emulated Arduino Mega 2560 (simavr) that runs firmware/build/rov.elf.
#
#   make -C simboard            build/simboard and build/probe.elf (the emulator's own test program)
#   make -C simboard selftest   the MS5837 maths against the datasheet's example
#
# Needs Debian's libsimavr-dev, libelf-dev (host) and gcc-avr, avr-libc (probe.elf).

CC ?= gcc
CFLAGS ?= -O2 -g
CFLAGS += -std=gnu11 -Wall -Wextra -Wno-unused-parameter
LDLIBS = -lsimavr -lelf -lutil -lm
AVR_CC = avr-gcc
AVR_CFLAGS = -mmcu=atmega2560 -DF_CPU=16000000UL -Os -Wall

BUILD = build
SRC = src/simboard.c src/sensors.c
HDR = src/sensors.h

all: $(BUILD)/simboard $(BUILD)/probe.elf

$(BUILD)/simboard: $(SRC) $(HDR) Makefile | $(BUILD)
	$(CC) $(CFLAGS) -o $@ $(SRC) $(LDLIBS)

$(BUILD)/probe.elf: probe/probe.c Makefile | $(BUILD)
	$(AVR_CC) $(AVR_CFLAGS) -o $@ probe/probe.c

$(BUILD):
	mkdir -p $(BUILD)

selftest: $(BUILD)/simboard
	$(BUILD)/simboard --selftest

clean:
	rm -rf $(BUILD)

.PHONY: all selftest clean
