// Stubs for compiling the examples of protocol/cpp/README.md (tests/protocol_cpp/test_header.py
// concatenates this file and the README's ```cpp blocks and compiles the result with avr-g++).
#include "daftc_protocol.h"

struct SerialStub {
    void begin(long) {}
    int available() { return 0; }
    int read() { return 0; }
    void write(const uint8_t*, size_t) {}
};
static SerialStub Serial;
void send_error(uint8_t code, uint8_t ref_id, uint16_t ref_seq);
static inline void hold_command(const daftc::Command&) {}
static inline void radio_write(uint8_t, const uint8_t*, size_t) {}
static inline void apply(const daftc::Command&) {}
static const uint8_t MY_ADDRESS = 3;
