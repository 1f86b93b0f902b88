// Calls every function of daftc_protocol.h once, so that a compile with -Wall -Wextra -Werror
// (avr-g++ -Os and host g++/clang++) checks the code generation of all of them, not only their
// declarations.  Linked twice (with use_everything_b.cpp) it also proves the header-only API has
// no one-definition-rule clashes between translation units.
#include "daftc_protocol.h"

#ifndef DAFTC_TU_NAME
#define DAFTC_TU_NAME use_everything_a
#endif

namespace {
volatile uint8_t g_sink;

void sink(daftc::Status st) { g_sink = static_cast<uint8_t>(g_sink + static_cast<uint8_t>(st)); }

#define DAFTC_USE_SERIAL(NAME, Type, name)                                   \
    {                                                                        \
        daftc::Type m = daftc::Type();                                       \
        uint8_t buf[daftc::MAX_ENCODED_FRAME];                               \
        size_t n = 0;                                                        \
        sink(daftc::name##_decode(in, len, &m));                             \
        sink(daftc::name##_validate(m));                                     \
        sink(daftc::name##_encode(m, buf, sizeof buf, &n));                  \
        sink(daftc::name##_frame_encode(m, buf, sizeof buf, &n));            \
    }
#define DAFTC_USE_RADIO(NAME, Type, name)                                    \
    {                                                                        \
        daftc::Type m = daftc::Type();                                       \
        uint8_t buf[daftc::RADIO_MAX_BODY];                                  \
        size_t n = 0;                                                        \
        sink(daftc::name##_radio_decode(in, len, &m));                       \
        sink(daftc::name##_radio_encode(m, buf, sizeof buf, &n));            \
    }
}  // namespace

extern "C" uint8_t DAFTC_TU_NAME(const uint8_t* in, size_t len) {
    DAFTC_MESSAGES(DAFTC_USE_SERIAL)
    DAFTC_RADIO_MESSAGES(DAFTC_USE_RADIO)
    daftc::FrameDecoder d;
    daftc::frame_decoder_init(&d);
    uint8_t id = 0;
    const uint8_t* payload = nullptr;
    size_t plen = 0;
    for (size_t i = 0; i < len; ++i) sink(daftc::frame_decoder_push(&d, in[i], &id, &payload, &plen));
    uint8_t out[daftc::MAX_ENCODED_FRAME];
    size_t n = 0;
    sink(daftc::frame_encode(id, payload, plen, out, sizeof out, &n));
    sink(daftc::frame_encode_raw(daftc::PROTOCOL_VERSION, id, payload, plen, out, sizeof out, &n));
    sink(daftc::radio_body_check(in, len, &id));
    return static_cast<uint8_t>(daftc::crc16(in, len) + daftc::serial_payload_size(id) +
                                daftc::radio_body_size(id) + d.counters.frames + g_sink);
}
