# daftc firmware: gateway and robot for the ATmega328P (Arduino Uno/Nano class, 16 MHz).
#
#   make                     build build/{gateway,robot}.{elf,hex}, print and check sizes
#   make upload TARGET=gateway PORT=/dev/ttyUSB0 [UPLOAD_BAUD=115200]   flash with avrdude
#   make stack               static worst-case stack use (-fstack-usage + call graph)
#   make cycles              the gateway logic's CPU cycles per tick, measured in simavr
#   make host-tests          build and run the host unit tests (g++)
#   make fuzz                build the libFuzzer target (clang++)
#   make native              build/native/libdaftc_sim.so: the logic for the emulator (g++)
#   make clean               remove build/ (keeps the RF24 cache in .deps/)
#
# Toolchain: Debian's gcc-avr 5.4 + avr-libc, Arduino AVR core 1.8.x from arduino-core-avr.
# RF24 (TMRh20) comes from PyPI's pyrf24 sdist, pinned by version and sha256 (tools/fetch_rf24.sh);
# once fetched into .deps/ the build is offline.  The protocol header is included from
# ../protocol/cpp, never copied.

MCU        := atmega328p
F_CPU      := 16000000L
FLASH_SIZE := 32768
RAM_SIZE   := 2048
LIMIT_PCT  := 50
# Static RAM budget: 16 team slots (protocol/definition.yaml defaults.max_robots) need ~1.1 kB;
# 1,400 B leaves 648 B for the stack, above the worst case `make stack` finds (~430 B).
RAM_LIMIT  := 1400

ARDUINO_DIR ?= /usr/share/arduino/hardware/arduino/avr
CORE_DIR    := $(ARDUINO_DIR)/cores/arduino
VARIANT_DIR := $(ARDUINO_DIR)/variants/standard
SPI_DIR     := $(ARDUINO_DIR)/libraries/SPI/src
WIRE_DIR    := $(ARDUINO_DIR)/libraries/Wire/src
PROTO_DIR   := ../protocol/cpp
DEPS_DIR    := .deps
RF24_DIR    := $(DEPS_DIR)/RF24-pyrf24-0.6.0
BUILD       := build

CC      := avr-gcc
CXX     := avr-g++
AR      := avr-gcc-ar
OBJCOPY := avr-objcopy
SIZE    := avr-size
HOSTCXX ?= g++
FUZZCXX ?= clang++

# READY's build_id: the first 4 bytes of the git hash, in a header that is rewritten only when
# the hash changes (so a commit rebuilds what uses it, and nothing else).
BUILD_ID := $(shell git rev-parse --short=8 HEAD 2>/dev/null)
BUILD_ID := $(if $(BUILD_ID),0x$(BUILD_ID)UL,0UL)
BUILD_ID_H := $(BUILD)/build_id.h

# Robot build options (the robot has no serial link: radio settings are fixed at build time).
# RF_CHANNEL, RF_DATA_RATE and FAILSAFE_MS default to protocol/definition.yaml's `defaults:` (via
# daftc_protocol.h and src/logic/fw_config.h); give them only to build something else.
ROBOT_ID    ?= 0
RF_CHANNEL  ?=
RF_DATA_RATE ?=
FAILSAFE_MS ?=

DEFS := -mmcu=$(MCU) -DF_CPU=$(F_CPU) -DARDUINO=10807 -DARDUINO_AVR_UNO -DARDUINO_ARCH_AVR \
        -DDECIMAL_DIG=__DECIMAL_DIG__ \
        $(if $(RF_CHANNEL),-DDAFTC_RF_CHANNEL=$(RF_CHANNEL)) \
        $(if $(RF_DATA_RATE),-DDAFTC_RF_DATA_RATE=$(RF_DATA_RATE))
OPT  := -Os -g -ffunction-sections -fdata-sections -flto -MMD -MP
# -Werror applies to project code only (the third-party sources build with -w).  Their headers come
# in through -I, not -isystem: avr-g++ wraps -isystem headers in extern "C", which breaks the core.
INC  := -I$(CORE_DIR) -I$(VARIANT_DIR) -I$(SPI_DIR) -I$(WIRE_DIR) \
        -I$(WIRE_DIR)/utility -I$(RF24_DIR) \
        -I$(PROTO_DIR) -Isrc/logic -Isrc/hw
CFLAGS_3P   := $(DEFS) $(OPT) -std=gnu11 -fno-fat-lto-objects -w
CXXFLAGS_3P := $(DEFS) $(OPT) -std=gnu++11 -fpermissive -fno-exceptions -fno-threadsafe-statics \
               -fno-fat-lto-objects -w
CXXFLAGS    := $(DEFS) $(OPT) -std=gnu++11 -fno-exceptions -fno-threadsafe-statics \
               -fno-fat-lto-objects -Wall -Wextra -Werror -include $(BUILD_ID_H)
LDFLAGS     := -mmcu=$(MCU) -Os -g -flto -fuse-linker-plugin -Wl,--gc-sections
ASFLAGS_3P  := $(DEFS) -c -g -x assembler-with-cpp -flto -MMD -MP

CORE_C   := $(wildcard $(CORE_DIR)/*.c)
CORE_CPP := $(wildcard $(CORE_DIR)/*.cpp)
CORE_S   := $(wildcard $(CORE_DIR)/*.S)

RF24_SRC := $(RF24_DIR)/RF24.cpp
RF24_STAMP := $(RF24_DIR)/RF24.h

STACK_USAGE_gateway := -fstack-usage

LOGIC_GATEWAY := src/logic/gateway.cpp src/logic/radio_timing.cpp src/logic/radio_v2.cpp
LOGIC_ROBOT   := src/logic/robot.cpp src/logic/safety.cpp src/logic/radio_v2.cpp src/logic/radio_timing.cpp
# Authentication (issue 15): AES-128, CMAC, the counter window; the robot and the host builds.
AUTH_LOGIC    := src/logic/aes128.cpp src/logic/cmac.cpp src/logic/auth.cpp

.PHONY: all gateway gateway_rf24 robot sizes upload clean stack host-tests fuzz rf24 cycles native FORCE
all: gateway robot gateway_rf24 sizes

$(BUILD_ID_H): FORCE
	@mkdir -p $(dir $@)
	@echo '#define DAFTC_BUILD_ID $(BUILD_ID)' > $@.tmp
	@cmp -s $@.tmp $@ || mv $@.tmp $@
	@rm -f $@.tmp

rf24: $(RF24_STAMP)
$(RF24_STAMP):
	tools/fetch_rf24.sh $(DEPS_DIR) >/dev/null
$(RF24_SRC): | $(RF24_STAMP)
	@:

# ---- per-target rules (core built per target: its Serial depends on the buffer sizes) --------
# $(1) target name, $(2) project sources, $(3) third-party C++ sources, $(4) third-party C
# sources, $(5) extra defines
define TARGET_RULES
$(1)_DIR := $(BUILD)/$(1)
$(1)_CORE_OBJS := $$(patsubst $(CORE_DIR)/%,$$($(1)_DIR)/core/%.o,$(CORE_C) $(CORE_CPP) $(CORE_S))
$(1)_PROJ_OBJS := $$(patsubst %,$$($(1)_DIR)/proj/%.o,$(2))
$(1)_LIB_OBJS := $$(patsubst %,$$($(1)_DIR)/lib/%.o,$(notdir $(3) $(4)))

$$($(1)_DIR)/core/%.c.o: $(CORE_DIR)/%.c | $(RF24_STAMP)
	@mkdir -p $$(dir $$@)
	$(CC) $(CFLAGS_3P) $(INC) $(5) -c $$< -o $$@
$$($(1)_DIR)/core/%.cpp.o: $(CORE_DIR)/%.cpp | $(RF24_STAMP)
	@mkdir -p $$(dir $$@)
	$(CXX) $(CXXFLAGS_3P) $(INC) $(5) -c $$< -o $$@
$$($(1)_DIR)/core/%.S.o: $(CORE_DIR)/%.S
	@mkdir -p $$(dir $$@)
	$(CC) $(ASFLAGS_3P) $(INC) $(5) $$< -o $$@
$$($(1)_DIR)/core.a: $$($(1)_CORE_OBJS)
	rm -f $$@
	$(AR) rcs $$@ $$^

$$($(1)_DIR)/proj/%.cpp.o: %.cpp | $(RF24_STAMP) $(BUILD_ID_H)
	@mkdir -p $$(dir $$@)
	$(CXX) $(CXXFLAGS) $(INC) $(5) -c $$< -o $$@

$$($(1)_DIR)/lib/RF24.cpp.o: $(RF24_SRC) | $(RF24_STAMP)
	@mkdir -p $$(dir $$@)
	$(CXX) $(CXXFLAGS_3P) $(INC) $(5) -c $$< -o $$@
$$($(1)_DIR)/lib/SPI.cpp.o: $(SPI_DIR)/SPI.cpp
	@mkdir -p $$(dir $$@)
	$(CXX) $(CXXFLAGS_3P) $(INC) $(5) -c $$< -o $$@
$$($(1)_DIR)/lib/Wire.cpp.o: $(WIRE_DIR)/Wire.cpp
	@mkdir -p $$(dir $$@)
	$(CXX) $(CXXFLAGS_3P) $(INC) $(5) -c $$< -o $$@
$$($(1)_DIR)/lib/twi.c.o: $(WIRE_DIR)/utility/twi.c
	@mkdir -p $$(dir $$@)
	$(CC) $(CFLAGS_3P) $(INC) $(5) -c $$< -o $$@

# -fstack-usage at link time (gateway only: avr-gcc 5.4's lto1 segfaults with it on the robot):
# the LTO partitions write their .su files into TMPDIR, kept in $(BUILD)/gateway/su/ for
# tools/stack_usage.py, which otherwise reads the frames from the disassembly.
$(BUILD)/$(1).elf: $$($(1)_PROJ_OBJS) $$($(1)_LIB_OBJS) $$($(1)_DIR)/core.a
	rm -rf $$($(1)_DIR)/su && mkdir -p $$($(1)_DIR)/su
	TMPDIR=$$(abspath $$($(1)_DIR)/su) $(CC) $(LDFLAGS) $$(STACK_USAGE_$(1)) -o $$@ $$($(1)_PROJ_OBJS) $$($(1)_LIB_OBJS) $$($(1)_DIR)/core.a -lm
$(BUILD)/$(1).hex: $(BUILD)/$(1).elf
	$(OBJCOPY) -O ihex -R .eeprom $$< $$@

$(1): $(BUILD)/$(1).hex

-include $$(shell find $$($(1)_DIR) -name '*.d' 2>/dev/null)
endef

# The gateway drives its nRF24 with the lean driver (src/hw/nrf24_lean.*); gateway_rf24 is the
# same image over RF24, the reference the lean driver is measured against (README.md).
$(eval $(call TARGET_RULES,gateway,src/hw/gateway_main.cpp src/hw/boot.cpp src/hw/uart.cpp src/hw/nrf24_lean.cpp $(LOGIC_GATEWAY),,,-DDAFTC_GATEWAY))
$(eval $(call TARGET_RULES,gateway_rf24,src/hw/gateway_main.cpp src/hw/boot.cpp src/hw/uart.cpp $(LOGIC_GATEWAY),$(RF24_SRC) $(SPI_DIR)/SPI.cpp,,-DDAFTC_GATEWAY -DDAFTC_RADIO_RF24))
$(eval $(call TARGET_RULES,robot,src/hw/robot_main.cpp src/hw/boot.cpp src/hw/auth_eeprom.cpp $(LOGIC_ROBOT) $(AUTH_LOGIC),$(RF24_SRC) $(SPI_DIR)/SPI.cpp $(WIRE_DIR)/Wire.cpp,$(WIRE_DIR)/utility/twi.c,-DDAFTC_ROBOT -DDAFTC_ROBOT_ID=$(ROBOT_ID) $(if $(FAILSAFE_MS),-DDAFTC_FAILSAFE_MS=$(FAILSAFE_MS)u)))

# The cycle benchmark (tools/cycle_bench.cpp): the gateway logic's CPU cycles per tick in simavr.
# It measures 4 and 12 robots, so it is built with a 12-slot table: its own buffers (~450 B) and
# 16 slots would leave its stack no room.
$(eval $(call TARGET_RULES,cycle_bench,tools/cycle_bench.cpp src/hw/uart.cpp src/hw/boot.cpp $(LOGIC_GATEWAY),,,-DDAFTC_GATEWAY -DDAFTC_MAX_ROBOTS=12))
# The authentication bench (tools/auth_bench.cpp): the AES/CMAC vectors on the AVR, and the cycles
# of one tag, seal and open over a 24-byte unit.
$(eval $(call TARGET_RULES,auth_bench,tools/auth_bench.cpp src/hw/uart.cpp src/hw/boot.cpp src/hw/auth_eeprom.cpp $(AUTH_LOGIC),,,-DDAFTC_GATEWAY -Itests))
# The v2 schedule's gateway logic per tick (tools/cycle_bench_v2.cpp), with the real 16-slot table.
$(eval $(call TARGET_RULES,cycle_bench_v2,tools/cycle_bench_v2.cpp src/hw/uart.cpp src/hw/boot.cpp $(LOGIC_GATEWAY),,,-DDAFTC_GATEWAY))
cycles: $(BUILD)/cycle_bench.elf $(BUILD)/cycle_bench_v2.elf $(BUILD)/auth_bench.elf
	tools/measure_cycles.sh $(BUILD)/cycle_bench.elf
	tools/measure_cycles.sh $(BUILD)/cycle_bench_v2.elf
	tools/measure_cycles.sh $(BUILD)/auth_bench.elf

# Flash = .text + .data (the initialisers live in flash); static RAM = .data + .bss + .noinit.
sizes: $(BUILD)/gateway.elf $(BUILD)/robot.elf
	@for t in gateway robot; do \
	  $(SIZE) -A $(BUILD)/$$t.elf | awk -v t=$$t -v fs=$(FLASH_SIZE) -v rs=$(RAM_SIZE) -v lim=$(LIMIT_PCT) -v rl=$(RAM_LIMIT) ' \
	    $$1==".text"{text=$$2} $$1==".data"{data=$$2} $$1==".bss"{bss=$$2} $$1==".noinit"{ni=$$2} \
	    END{flash=text+data; ram=data+bss+ni; \
	        printf "%-8s flash %6d / %d B (%5.1f %%)   static RAM %5d / %d B (%5.1f %%)   limit %d %% flash, %d B RAM\n", \
	               t, flash, fs, 100.0*flash/fs, ram, rs, 100.0*ram/rs, lim, rl; \
	        if (100.0*flash/fs > lim) { printf "%s: flash over the %d %% limit\n", t, lim; exit 1 } \
	        if (ram > rl) { printf "%s: static RAM over the %d B limit\n", t, rl; exit 1 }}' \
	  || exit 1; \
	done

TARGET ?=
PORT ?=
UPLOAD_BAUD ?= 115200
upload: $(if $(filter gateway robot,$(TARGET)),$(BUILD)/$(TARGET).hex)
	@test -n "$(filter gateway robot,$(TARGET))" -a -n "$(PORT)" || { echo "usage: make upload TARGET=gateway|robot PORT=/dev/ttyUSB0 [UPLOAD_BAUD=115200]"; exit 2; }
	avrdude -p m328p -c arduino -P $(PORT) -b $(UPLOAD_BAUD) -D -U flash:w:$(BUILD)/$(TARGET).hex:i

# Static bound (loose: every indirect call may reach every virtual), then the MEASURED headroom:
# the stack canary (boot.cpp paints free RAM) read at the end of firmware-in-the-loop runs of the
# real images (16 robots, schedule v2, with a dead robot and a lossy one; bench/fil.py), when
# the harness (make -C simavr) and the repository's Python environment are there.
PYTHON ?= $(firstword $(wildcard ../.venv/bin/python) python3)
stack: all
	python3 tools/stack_usage.py $(BUILD)/gateway.elf --su $(BUILD)/gateway/su
	python3 tools/stack_usage.py $(BUILD)/robot.elf
	@if [ -x simavr/build/fil_harness ]; then \
		$(PYTHON) ../bench/fil.py --only-schedule --v2 --schedule-sizes 16 --schedule-seconds 0.3 \
			--degradation | grep '^stack headroom'; \
	else echo "stack headroom measured: skipped (build the FIL harness: make -C firmware/simavr)"; fi

# ---- host builds ------------------------------------------------------------------------------
HOST_FLAGS := -std=c++11 -O1 -g -Wall -Wextra -Werror -I$(PROTO_DIR) -Isrc/logic -Itests
HOST_LOGIC := src/logic/gateway.cpp src/logic/radio_timing.cpp src/logic/robot.cpp \
              src/logic/safety.cpp src/logic/radio_v2.cpp $(AUTH_LOGIC)
HOST_TESTS := $(wildcard tests/test_*.cpp)

$(BUILD)/host/firmware_tests: $(HOST_TESTS) tests/sim.h tests/check.h tests/main.cpp $(HOST_LOGIC) $(wildcard src/logic/*.h) $(PROTO_DIR)/daftc_protocol.h
	@mkdir -p $(dir $@)
	$(HOSTCXX) $(HOST_FLAGS) -fsanitize=address,undefined -fno-sanitize-recover=all \
	  -o $@ tests/main.cpp $(HOST_TESTS) $(HOST_LOGIC)

# The firmware's AuthEndpoint on the command line, for the host/firmware cross-tests.
$(BUILD)/host/auth_tool: tools/auth_tool.cpp $(AUTH_LOGIC) $(wildcard src/logic/*.h) $(PROTO_DIR)/daftc_protocol.h
	@mkdir -p $(dir $@)
	$(HOSTCXX) $(HOST_FLAGS) -fsanitize=address,undefined -fno-sanitize-recover=all -o $@ $< $(AUTH_LOGIC)

host-tests: $(BUILD)/host/firmware_tests
	$(BUILD)/host/firmware_tests

FUZZ_FLAGS := -std=c++11 -O1 -g -Wall -Wextra -Werror -I$(PROTO_DIR) -Isrc/logic -Itests \
              -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined
$(BUILD)/fuzz/fuzz_gateway_serial: fuzz/fuzz_gateway_serial.cpp $(HOST_LOGIC) $(wildcard src/logic/*.h) tests/sim.h
	@mkdir -p $(dir $@)
	$(FUZZCXX) $(FUZZ_FLAGS) -o $@ fuzz/fuzz_gateway_serial.cpp $(HOST_LOGIC)

# The robot's radio receive path (auth_open + Robot::on_radio) and the structure-aware target that
# seals the fuzzer's units with the key, so it gets past the MAC (issue 15).
$(BUILD)/fuzz/fuzz_robot_radio: fuzz/fuzz_robot_radio.cpp $(HOST_LOGIC) $(wildcard src/logic/*.h)
	@mkdir -p $(dir $@)
	$(FUZZCXX) $(FUZZ_FLAGS) -o $@ fuzz/fuzz_robot_radio.cpp $(HOST_LOGIC)
$(BUILD)/fuzz/fuzz_auth_structured: fuzz/fuzz_auth_structured.cpp $(HOST_LOGIC) $(wildcard src/logic/*.h)
	@mkdir -p $(dir $@)
	$(FUZZCXX) $(FUZZ_FLAGS) -o $@ fuzz/fuzz_auth_structured.cpp $(HOST_LOGIC)

# The robot's wired v2 path (Robot::on_group through RobotAuth, keyed), validly tagged units.
$(BUILD)/fuzz/fuzz_robot_v2_auth: fuzz/fuzz_robot_v2_auth.cpp $(HOST_LOGIC) $(wildcard src/logic/*.h)
	@mkdir -p $(dir $@)
	$(FUZZCXX) $(FUZZ_FLAGS) -o $@ fuzz/fuzz_robot_v2_auth.cpp $(HOST_LOGIC)

# The gateway's radio relay path: ACK payloads from the fuzzer in the robots' place.
$(BUILD)/fuzz/fuzz_gateway_radio: fuzz/fuzz_gateway_radio.cpp $(HOST_LOGIC) $(wildcard src/logic/*.h) tests/sim.h
	@mkdir -p $(dir $@)
	$(FUZZCXX) $(FUZZ_FLAGS) -o $@ fuzz/fuzz_gateway_radio.cpp $(HOST_LOGIC)

# The gateway's radio schedule v2 relay path: the UPLINK window's packets from the fuzzer.
$(BUILD)/fuzz/fuzz_gateway_v2_radio: fuzz/fuzz_gateway_v2_radio.cpp $(HOST_LOGIC) $(wildcard src/logic/*.h) tests/sim.h
	@mkdir -p $(dir $@)
	$(FUZZCXX) $(FUZZ_FLAGS) -o $@ fuzz/fuzz_gateway_v2_radio.cpp $(HOST_LOGIC)

fuzz: $(BUILD)/fuzz/fuzz_gateway_serial $(BUILD)/fuzz/fuzz_robot_radio $(BUILD)/fuzz/fuzz_auth_structured \
      $(BUILD)/fuzz/fuzz_gateway_radio $(BUILD)/fuzz/fuzz_robot_v2_auth $(BUILD)/fuzz/fuzz_gateway_v2_radio

# The emulator's native core (sim_robot/native.py): the same src/logic sources, built with the
# host's g++ into a shared library with a C ABI (native/sim_abi.cpp).  `./run setup` builds it.
NATIVE_LIB   := $(BUILD)/native/libdaftc_sim.so
NATIVE_FLAGS := -std=c++11 -O2 -fPIC -shared -fvisibility=hidden -fno-exceptions -fno-rtti \
                -Wall -Wextra -Werror -I$(PROTO_DIR) -Isrc/logic
$(NATIVE_LIB): native/sim_abi.cpp $(HOST_LOGIC) $(wildcard src/logic/*.h) $(PROTO_DIR)/daftc_protocol.h
	@mkdir -p $(dir $@)
	$(HOSTCXX) $(NATIVE_FLAGS) -o $@.tmp native/sim_abi.cpp $(HOST_LOGIC)
	mv $@.tmp $@

native: $(NATIVE_LIB)

# A tiny libsimavr runner for the firmware tests (tests/firmware/test_simavr_firmware.py).
$(BUILD)/host/simavr_run: tools/simavr_run.c
	@mkdir -p $(dir $@)
	cc -std=c11 -O1 -Wall -Wextra -Werror $$(pkg-config --cflags simavr) -o $@ $< $$(pkg-config --libs simavr) -lelf

clean:
	rm -rf $(BUILD)
