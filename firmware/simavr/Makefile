# firmware/simavr: the firmware-in-the-loop harness (libsimavr) for the daftc gateway and robots.
#   make            build/fil_harness
#   make clean
CC      ?= cc
CFLAGS  ?= -O2 -g
CFLAGS  += -std=gnu11 -Wall -Wextra -Werror $(shell pkg-config --cflags simavr libelf)
LDLIBS  += $(shell pkg-config --libs simavr libelf) -lpthread
BUILD   := build
SRCS    := src/harness.c src/nrf24.c src/mpu6050.c src/timer_hold.c
OBJS    := $(patsubst src/%.c,$(BUILD)/%.o,$(SRCS))

.PHONY: all clean
all: $(BUILD)/fil_harness

$(BUILD)/%.o: src/%.c src/nrf24.h src/mpu6050.h src/timer_hold.h
	@mkdir -p $(BUILD)
	$(CC) $(CFLAGS) -c $< -o $@

$(BUILD)/fil_harness: $(OBJS)
	$(CC) $(CFLAGS) -o $@ $(OBJS) $(LDLIBS)

clean:
	rm -rf $(BUILD)
