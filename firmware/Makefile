# The board firmware for the Arduino Mega 2560 (ATmega2560, 16 MHz) and its host tests.
#   make -C firmware                      build/rov.elf, build/rov.hex, flash/RAM use
#   make -C firmware host-test            the logic built with g++ and tested on this machine
#   make -C firmware flash PORT=/dev/ttyACM0
# The MAVLink C headers are generated at build time by pymavlink's mavgen from the
# common.xml that the installed pymavlink carries, and the parameter table from
# rov_hil/core/parameters.toml (both never committed, never hand-written).

BUILD    ?= build
PYTHON   ?= $(firstword $(wildcard ../.venv/bin/python) python3)
PORT     ?= /dev/ttyACM0
RAM_BUDGET ?= 6144

MCU      = atmega2560
F_CPU    = 16000000UL
CXX_AVR  = avr-g++
OBJCOPY  = avr-objcopy
SIZE     = avr-size
HOSTCXX  ?= g++

SRC_LOGIC = src/relays.cpp src/ahrs.cpp src/control.cpp src/failsafe.cpp src/params.cpp src/storage.cpp \
            src/text.cpp src/sensors.cpp src/scheduler.cpp src/mav_table.cpp src/sha256.cpp \
            src/app.cpp src/link.cpp src/gcs.cpp src/signing.cpp src/outbox.cpp src/telemetry.cpp \
            src/commands.cpp src/gcs_params.cpp src/flight.cpp src/sources.cpp src/nav.cpp src/records.cpp src/mission.cpp
SRC_AVR   = $(SRC_LOGIC) src/hal_avr.cpp src/main_avr.cpp
SRC_TEST  = tests/harness.cpp tests/test_units.cpp tests/test_app.cpp tests/test_link.cpp tests/test_missions.cpp \
            tests/hal_host.cpp tests/fake_bus.cpp

MAVDIR   = $(BUILD)/mavlink
MAVSTAMP = $(MAVDIR)/.generated
GENDIR   = $(BUILD)/gen
PARAMS_H = $(GENDIR)/params_table.h
HEADERS  = $(wildcard src/*.h) $(PARAMS_H)
# What the generated parameter table is made from: the table, the packaged vehicle, and the
# Python that derives defaults and budget constants from them.
PARAM_SOURCES = $(wildcard ../rov_hil/core/parameters.toml ../rov_hil/core/parameters.py ../rov_hil/core/wear.py \
                  ../rov_hil/vehicles/amc_rov_iv.toml ../rov_hil/firmware_sim/params_codegen.py \
                  ../rov_hil/firmware_sim/board_params.py ../rov_hil/control/autopilot.py ../rov_hil/model/relays.py \
                  ../rov_hil/model/vehicle.py ../rov_hil/sim/sensors.py)

COMMON_FLAGS = -Wall -Wextra -Wno-unused-parameter -I src -I $(GENDIR) -I $(MAVDIR) -I $(MAVDIR)/common
AVR_FLAGS = -mmcu=$(MCU) -DF_CPU=$(F_CPU) -Os -std=gnu++11 -fno-exceptions -fno-rtti \
            -fno-threadsafe-statics -ffunction-sections -fdata-sections $(COMMON_FLAGS)
# avr-libc's float printf so that "%g" in STATUSTEXT reads as firmware_sim's f"{v:g}".
AVR_LDFLAGS = -mmcu=$(MCU) -Wl,--gc-sections -Wl,-u,vfprintf -lprintf_flt -lm
HOST_FLAGS = -O1 -g -std=gnu++11 -fno-exceptions $(COMMON_FLAGS) -DHOST_TEST

.PHONY: all host-test relay-trace logic-trace cycles flash clean size mavlink params

all: $(BUILD)/rov.hex size

mavlink: $(MAVSTAMP)

$(MAVSTAMP):
	@mkdir -p $(MAVDIR)
	@XML=$$($(PYTHON) -c 'import os, pymavlink; print(os.path.join(os.path.dirname(pymavlink.__file__), "dialects", "v20", "common.xml"))') && \
	 TPL=$$($(PYTHON) -c 'import os, pymavlink; print(os.path.join(os.path.dirname(pymavlink.__file__), "generator", "C", "include_v2.0", "mavlink_helpers.h"))') && \
	 test -f "$$XML" || { echo "firmware: no common.xml in the installed pymavlink ($$XML)"; exit 1; } ; \
	 test -f "$$TPL" || { echo "firmware: pymavlink has no C templates ($$TPL)"; exit 1; } ; \
	 $(PYTHON) -m pymavlink.tools.mavgen --lang=C --wire-protocol=2.0 --output $(MAVDIR) "$$XML" >$(MAVDIR)/mavgen.log 2>&1 || { cat $(MAVDIR)/mavgen.log; exit 1; }
	@touch $@

# The board's parameter table and relay constants, from rov_hil/core/parameters.toml and the
# packaged vehicle file (never committed, never hand-written).
params: $(PARAMS_H)

$(PARAMS_H): $(PARAM_SOURCES)
	@mkdir -p $(GENDIR)
	PYTHONPATH=$(abspath ..)$${PYTHONPATH:+:$$PYTHONPATH} $(PYTHON) -m rov_hil.firmware_sim.params_codegen cpp $@

AVR_OBJS = $(patsubst src/%.cpp,$(BUILD)/avr/%.o,$(SRC_AVR))

$(BUILD)/avr/%.o: src/%.cpp $(HEADERS) $(MAVSTAMP)
	@mkdir -p $(dir $@)
	$(CXX_AVR) $(AVR_FLAGS) -c $< -o $@

$(BUILD)/rov.elf: $(AVR_OBJS)
	$(CXX_AVR) $(AVR_OBJS) $(AVR_LDFLAGS) -o $@
	@if avr-nm $@ | grep -qE ' T (malloc|free|realloc|calloc)$$'; then echo "firmware: the heap is linked in (malloc): not allowed"; exit 1; fi

$(BUILD)/rov.hex: $(BUILD)/rov.elf
	$(OBJCOPY) -O ihex -R .eeprom $< $@

# Flash and RAM use; fails when data + bss exceed the budget (the rest is the stack).
size: $(BUILD)/rov.elf
	@$(SIZE) -A $< | awk -v budget=$(RAM_BUDGET) ' \
	  $$1 == ".text" { text = $$2 } $$1 == ".data" { data = $$2 } $$1 == ".bss" { bss = $$2 } $$1 == ".noinit" { noinit = $$2 } \
	  END { ram = data + bss + noinit; \
	        printf "flash: %d bytes (.text %d + .data %d) of 262144 (%.1f%%)\n", text + data, text, data, 100 * (text + data) / 262144; \
	        printf "RAM: %d bytes (data %d + bss %d + noinit %d) of 8192; budget %d; stack and margin %d\n", ram, data, bss, noinit, budget, 8192 - ram; \
	        if (ram > budget) { printf "firmware: RAM %d bytes is over the %d-byte budget\n", ram, budget; exit 1 } }'

HOST_OBJS = $(patsubst %.cpp,$(BUILD)/host/%.o,$(SRC_LOGIC) $(SRC_TEST))

$(BUILD)/host/%.o: %.cpp $(HEADERS) $(wildcard tests/*.h) $(MAVSTAMP)
	@mkdir -p $(dir $@)
	$(HOSTCXX) $(HOST_FLAGS) -I tests -c $< -o $@

$(BUILD)/host-tests: $(HOST_OBJS)
	$(HOSTCXX) $(HOST_OBJS) -lm -o $@

host-test: $(BUILD)/host-tests
	./$(BUILD)/host-tests

# The relay logic as a stdin/stdout filter (tests/test_firmware_board_host.py compares it
# with rov_hil/model/relays.py).
relay-trace: $(BUILD)/relay-trace

$(BUILD)/relay-trace: tests/relay_trace.cpp src/relays.cpp src/relays.h src/util.h $(PARAMS_H)
	@mkdir -p $(BUILD)
	$(HOSTCXX) -O1 -std=gnu++11 -I src -I $(GENDIR) tests/relay_trace.cpp src/relays.cpp -lm -o $@

# The attitude filter and the mode laws as a filter (compared with rov_hil/firmware_sim/ahrs.py and
# rov_hil/control/autopilot.py by the same test file).
logic-trace: $(BUILD)/logic-trace

$(BUILD)/logic-trace: tests/logic_trace.cpp src/ahrs.cpp src/control.cpp src/ahrs.h src/control.h src/util.h
	@mkdir -p $(BUILD)
	$(HOSTCXX) -O1 -std=gnu++11 -I src tests/logic_trace.cpp src/ahrs.cpp src/control.cpp -lm -o $@

# Cycle costs of the heavy pieces on the AVR (bench/bench_firmware_avr.py runs it on simavr).
cycles: $(BUILD)/cycles.elf

CYCLES_SRC = tests/avr_cycles.cpp src/ahrs.cpp src/control.cpp src/relays.cpp src/sensors.cpp src/mav_table.cpp src/text.cpp \
             src/sha256.cpp

$(BUILD)/cycles.elf: $(CYCLES_SRC) $(HEADERS) $(MAVSTAMP)
	@mkdir -p $(BUILD)
	$(CXX_AVR) $(AVR_FLAGS) $(CYCLES_SRC) $(AVR_LDFLAGS) -o $@

flash: $(BUILD)/rov.hex
	avrdude -c wiring -p m2560 -P $(PORT) -b 115200 -D -U flash:w:$(BUILD)/rov.hex:i

clean:
	rm -rf $(BUILD)
