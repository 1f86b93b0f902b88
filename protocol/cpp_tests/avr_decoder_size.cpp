// What a gateway's serial receive path links in: one FrameDecoder and, per completed frame, the
// matching <message>_decode.  tests/protocol_cpp/test_header.py compiles this with
// avr-g++ -mmcu=atmega328p -Os and bounds the code (.text) and RAM (.bss) it takes.
// With -DDAFTC_PUSH_ONLY only frame_decoder_push (COBS, CRC, id and length checks) is measured.
#include "daftc_protocol.h"

daftc::FrameDecoder g_decoder;
volatile uint8_t g_result;

extern "C" void daftc_rx_init() { daftc::frame_decoder_init(&g_decoder); }

#ifndef DAFTC_PUSH_ONLY
namespace {
// the firmware keeps the last message of each kind
#define DAFTC_SIZE_LAST(NAME, Type, name) daftc::Type g_last_##name;
DAFTC_MESSAGES(DAFTC_SIZE_LAST)
#define DAFTC_SIZE_DECODE(NAME, Type, name)                                  \
    case daftc::MSG_##NAME: return daftc::name##_decode(payload, len, &g_last_##name);
daftc::Status dispatch(uint8_t id, const uint8_t* payload, size_t len) {
    switch (id) {
        DAFTC_MESSAGES(DAFTC_SIZE_DECODE)
    default: return daftc::STATUS_ERR_UNKNOWN_ID;
    }
}
}  // namespace
#endif

// Push one received byte; returns the status of the frame or of its message decode.
extern "C" uint8_t daftc_rx(uint8_t byte) {
    uint8_t id = 0;
    const uint8_t* payload = nullptr;
    size_t len = 0;
    const daftc::Status st = daftc::frame_decoder_push(&g_decoder, byte, &id, &payload, &len);
#ifdef DAFTC_PUSH_ONLY
    if (st == daftc::STATUS_OK) g_result = static_cast<uint8_t>(id + payload[0] + len);
    return st;
#else
    if (st != daftc::STATUS_OK) return st;
    return dispatch(id, payload, len);
#endif
}
