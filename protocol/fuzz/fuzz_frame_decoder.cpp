// libFuzzer target for the C++ serial stream decoder in protocol/cpp/daftc_protocol.h.
//
// Built twice by protocol/fuzz/build.sh (clang++ -fsanitize=fuzzer,address,undefined):
//
//   fuzz_frame_decoder_raw         the input is a byte stream, pushed byte by byte into
//                                  frame_decoder_push; it is also tried as one radio body.
//   fuzz_frame_decoder_structured  (-DDAFTC_FUZZ_STRUCTURED) the input is a list of records;
//                                  frame records get a correct CRC and COBS (frame_encode_raw)
//                                  so they pass the CRC check and reach the message decoders.
//
// Structured records, one after the other until the input ends:
//   tag & 0x80:  garbage: the next (tag & 0x3F) + 1 bytes are pushed as they are.
//   otherwise:   a frame: [version if tag & 0x40] msg_id payload..., where the payload length is
//                tag & 0x3F, or the message's own payload size when (tag & 0x3F) == 0x3F; the
//                harness pushes 0x00 (ending whatever came before) and then the encoded frame, and
//                knows exactly what the decoder must answer (OK, version, unknown_id or bad_length).
//
// After every push the invariants I1..I5 written in the header's decoder section are checked;
// every decoded frame is run through the matching <message>_decode, compared field by field and
// status by status with a reference decoder written here against the header's X-macros
// (DAFTC_FIELDS_*, DAFTC_LIMITS_*), and on success re-encoded (payload, frame and radio body) and
// compared byte for byte (I6, I7).  After the input, 0x00 and
// a valid frame must still come through (I6).  A violation calls __builtin_trap().
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include "daftc_protocol.h"

using namespace daftc;

namespace {

#define REQUIRE(cond)                                                                        \
    do {                                                                                     \
        if (!(cond)) __builtin_trap();                                                       \
    } while (0)

bool counters_equal(const DecoderCounters& a, const DecoderCounters& b) {
    return a.frames == b.frames && a.cobs == b.cobs && a.oversize == b.oversize && a.crc == b.crc &&
           a.truncated == b.truncated && a.version == b.version && a.unknown_id == b.unknown_id &&
           a.bad_length == b.bad_length;
}

// The counter a push status must bump (nullptr: none).
uint16_t* counter_for(DecoderCounters* c, Status st) {
    switch (st) {
    case STATUS_OK: return &c->frames;
    case STATUS_ERR_COBS: return &c->cobs;
    case STATUS_ERR_OVERSIZE: return &c->oversize;
    case STATUS_ERR_CRC: return &c->crc;
    case STATUS_ERR_TRUNCATED: return &c->truncated;
    case STATUS_ERR_VERSION: return &c->version;
    case STATUS_ERR_UNKNOWN_ID: return &c->unknown_id;
    case STATUS_ERR_LENGTH: return &c->bad_length;
    default: return nullptr;
    }
}

// ---- I7: per-message decode / re-encode ---------------------------------------------------------

template <typename T>
void fill_sentinel(T* m) {
    memset(static_cast<void*>(m), 0xA5, sizeof *m);
}

#define FUZZ_RADIO_ROUNDTRIP(NAME, Type, name)                                               \
    void radio_roundtrip(const Type& m, const uint8_t* payload, size_t len) {                \
        uint8_t body[RADIO_MAX_BODY];                                                        \
        size_t nb = 0;                                                                       \
        REQUIRE(name##_radio_encode(m, body, sizeof body, &nb) == STATUS_OK);                \
        REQUIRE(nb == NAME##_RADIO_BODY_SIZE && nb <= RADIO_MAX_BODY && body[0] == MSG_##NAME); \
        REQUIRE(radio_body_size(body[0]) == nb);                                             \
        Type back = m; /* keeps the robot field, which the radio leg does not carry */       \
        REQUIRE(name##_radio_decode(body, nb, &back) == STATUS_OK);                          \
        uint8_t re[MAX_PAYLOAD];                                                             \
        size_t nr = 0;                                                                       \
        REQUIRE(name##_encode(back, re, sizeof re, &nr) == STATUS_OK);                       \
        REQUIRE(nr == len && memcmp(re, payload, len) == 0);                                 \
    }
DAFTC_RADIO_MESSAGES(FUZZ_RADIO_ROUNDTRIP)

template <typename T>
void radio_roundtrip(const T&, const uint8_t*, size_t) {}  // serial-only messages

// An independent reference decoder, written against the X-macros only: little-endian bytes in
// wire order, each integer field as wide as its C++ type, and the DAFTC_LIMITS_* data.
template <typename T>
T from_le(uint64_t u, size_t bytes) {
    const bool is_signed = static_cast<T>(-1) < static_cast<T>(0);
    const uint64_t top = static_cast<uint64_t>(1) << (8u * bytes - 1u);
    if (is_signed && (u & top) != 0u) return static_cast<T>(static_cast<int64_t>(u) - static_cast<int64_t>(top << 1));
    return static_cast<T>(u);
}
#define FUZZ_REF_INT(f)                                                                      \
    {                                                                                        \
        uint64_t u = 0;                                                                      \
        for (size_t k = 0; k < sizeof ref.f; ++k) u |= static_cast<uint64_t>(payload[off + k]) << (8u * k); \
        ref.f = from_le<decltype(ref.f)>(u, sizeof ref.f);                                   \
        off += sizeof ref.f;                                                                 \
    }
#define FUZZ_REF_BYTES(f, N)                                                                 \
    memcpy(ref.f, payload + off, N);                                                         \
    off += N;
#define FUZZ_WITHIN(f, lo, hi, bad)                                                          \
    within = within && static_cast<long long>(ref.f) >= static_cast<long long>(lo) &&        \
             static_cast<long long>(ref.f) <= static_cast<long long>(hi) &&                  \
             (static_cast<unsigned long long>(static_cast<long long>(ref.f)) & (bad)) == 0u;
#define FUZZ_SAME_INT(f) REQUIRE(m.f == ref.f);
#define FUZZ_SAME_BYTES(f, N) REQUIRE(memcmp(m.f, ref.f, N) == 0);

// A frame came through: decode it, compare with the reference decoder, and if that succeeds
// re-encode it every way.
#define FUZZ_CHECK_MESSAGE(NAME, Type, name)                                                 \
    case MSG_##NAME: {                                                                       \
        Type ref;                                                                            \
        fill_sentinel(&ref);                                                                 \
        size_t off = 0;                                                                      \
        DAFTC_FIELDS_##NAME(FUZZ_REF_INT, FUZZ_REF_BYTES)                                    \
        REQUIRE(off == len && len == NAME##_PAYLOAD_SIZE);                                   \
        bool within = true;                                                                  \
        DAFTC_LIMITS_##NAME(FUZZ_WITHIN)                                                     \
        Type m;                                                                              \
        fill_sentinel(&m);                                                                   \
        Type before;                                                                         \
        memcpy(static_cast<void*>(&before), &m, sizeof m);                                   \
        const Status st = name##_decode(payload, len, &m);                                   \
        if (!within) REQUIRE(st == STATUS_ERR_RANGE);                                        \
        if (within && DAFTC_LIMITS_EXACT) REQUIRE(st == STATUS_OK);                          \
        if (st != STATUS_OK) {                                                               \
            REQUIRE(st == STATUS_ERR_RANGE); /* the length was checked by the decoder */     \
            REQUIRE(memcmp(&m, &before, sizeof m) == 0);                                     \
            REQUIRE(name##_validate(ref) == STATUS_ERR_RANGE);                               \
            return;                                                                          \
        }                                                                                    \
        DAFTC_FIELDS_##NAME(FUZZ_SAME_INT, FUZZ_SAME_BYTES)                                  \
        REQUIRE(name##_validate(m) == STATUS_OK);                                            \
        uint8_t re[MAX_PAYLOAD];                                                             \
        size_t nr = 0;                                                                       \
        REQUIRE(name##_encode(m, re, sizeof re, &nr) == STATUS_OK);                          \
        REQUIRE(nr == len && memcmp(re, payload, len) == 0);                                 \
        uint8_t frame[MAX_ENCODED_FRAME];                                                    \
        size_t nf = 0;                                                                       \
        REQUIRE(name##_frame_encode(m, frame, sizeof frame, &nf) == STATUS_OK);              \
        REQUIRE(nf == len + FRAME_OVERHEAD + 2u && nf <= MAX_ENCODED_FRAME);                 \
        reencoded_frame_decodes(frame, nf, MSG_##NAME, payload, len);                        \
        radio_roundtrip(m, payload, len);                                                    \
        return;                                                                              \
    }

void reencoded_frame_decodes(const uint8_t* frame, size_t n, uint8_t id, const uint8_t* payload, size_t len);

void check_message(uint8_t msg_id, const uint8_t* payload, size_t len) {
    switch (msg_id) {
        DAFTC_MESSAGES(FUZZ_CHECK_MESSAGE)
    default: break;
    }
    __builtin_trap();  // I4: the decoder returned a frame of no serial message
}

// ---- the checked push (I1..I5) ------------------------------------------------------------------

struct Pushed {
    Status st;
    uint8_t id;
    const uint8_t* payload;
    size_t len;
};

Pushed checked_push(FrameDecoder* d, uint8_t byte) {
    const DecoderCounters before = d->counters;
    Pushed p;
    p.id = 0xEE;
    p.payload = nullptr;
    p.len = 12345u;
    p.st = frame_decoder_push(d, byte, &p.id, &p.payload, &p.len);
    // I1
    REQUIRE(d->enc_len <= MAX_ENCODED_FRAME - 1u);
    REQUIRE(d->raw_len <= MAX_RAW_FRAME);
    // I2
    REQUIRE(d->enc_len == 0u ? d->raw_len == 0u : d->raw_len + 1u <= d->enc_len);
    // I3
    DecoderCounters expect = before;
    if (p.st != STATUS_NEED_MORE) {
        uint16_t* c = counter_for(&expect, p.st);
        REQUIRE(c != nullptr);  // I5: no other status comes out of a push
        *c = static_cast<uint16_t>(*c + 1u);
    }
    REQUIRE(counters_equal(expect, d->counters));
    // I5
    if (p.st == STATUS_ERR_OVERSIZE) {
        REQUIRE(byte != FRAME_DELIMITER);
    } else if (p.st != STATUS_NEED_MORE) {
        REQUIRE(byte == FRAME_DELIMITER);
    }
    // I4
    if (p.st == STATUS_OK) {
        REQUIRE(p.len != 0u && p.len == serial_payload_size(p.id));
        REQUIRE(p.payload >= d->buf && p.payload + p.len <= d->buf + sizeof d->buf);
    } else {
        REQUIRE(p.id == 0xEE && p.payload == nullptr && p.len == 12345u);
    }
    return p;
}

Pushed push_and_check(FrameDecoder* d, uint8_t byte) {
    const Pushed p = checked_push(d, byte);
    if (p.st == STATUS_OK) {
        // copy first: the payload lives in the decoder and the checks below use other decoders
        uint8_t copy[MAX_PAYLOAD];
        memcpy(copy, p.payload, p.len);
        check_message(p.id, copy, p.len);
    }
    return p;
}

// I6: a frame pushed into a fresh decoder (after any state, a 0x00 resynchronises) comes through.
void expect_frame(FrameDecoder* d, const uint8_t* frame, size_t n, uint8_t id, const uint8_t* payload, size_t len) {
    checked_push(d, FRAME_DELIMITER);
    for (size_t i = 0; i + 1u < n; ++i) REQUIRE(checked_push(d, frame[i]).st == STATUS_NEED_MORE);
    const Pushed p = checked_push(d, frame[n - 1u]);
    REQUIRE(p.st == STATUS_OK && p.id == id && p.len == len && memcmp(p.payload, payload, len) == 0);
}

void reencoded_frame_decodes(const uint8_t* frame, size_t n, uint8_t id, const uint8_t* payload, size_t len) {
    FrameDecoder fresh;
    frame_decoder_init(&fresh);
    expect_frame(&fresh, frame, n, id, payload, len);
}

// The end-of-input check: whatever came before, 0x00 + a valid frame still decodes.
void valid_frame_still_decodes(FrameDecoder* d) {
    Estop e;
    e.reason = 2;
    uint8_t payload[ESTOP_PAYLOAD_SIZE];
    size_t np = 0;
    REQUIRE(estop_encode(e, payload, sizeof payload, &np) == STATUS_OK);
    uint8_t frame[MAX_ENCODED_FRAME];
    size_t nf = 0;
    REQUIRE(frame_encode(MSG_ESTOP, payload, np, frame, sizeof frame, &nf) == STATUS_OK);
    expect_frame(d, frame, nf, MSG_ESTOP, payload, np);
}

#ifndef DAFTC_FUZZ_STRUCTURED
// ---- raw mode -----------------------------------------------------------------------------------

#define FUZZ_RADIO_DECODE(NAME, Type, name)                                                  \
    case MSG_##NAME: {                                                                       \
        Type m;                                                                              \
        fill_sentinel(&m);                                                                   \
        Type before;                                                                         \
        memcpy(static_cast<void*>(&before), &m, sizeof m);                                   \
        const Status st = name##_radio_decode(data, size, &m);                               \
        if (st != STATUS_OK) {                                                               \
            REQUIRE(st == STATUS_ERR_RANGE && memcmp(&m, &before, sizeof m) == 0);           \
            return;                                                                          \
        }                                                                                    \
        uint8_t body[RADIO_MAX_BODY];                                                        \
        size_t nb = 0;                                                                       \
        REQUIRE(name##_radio_encode(m, body, sizeof body, &nb) == STATUS_OK);                \
        REQUIRE(nb == size && memcmp(body, data, size) == 0);                                \
        return;                                                                              \
    }

void check_radio_body(const uint8_t* data, size_t size) {
    if (data == nullptr) return;
    uint8_t id = 0;
    const Status st = radio_body_check(data, size, &id);
    if (st != STATUS_OK) {
        REQUIRE(st == STATUS_ERR_LENGTH || st == STATUS_ERR_UNKNOWN_ID);
        return;
    }
    REQUIRE(size <= RADIO_MAX_BODY && id == data[0]);
    switch (id) {
        DAFTC_RADIO_MESSAGES(FUZZ_RADIO_DECODE)
    default: break;
    }
    __builtin_trap();  // radio_body_check accepted an id with no radio decoder
}

void run(const uint8_t* data, size_t size) {
    FrameDecoder d;
    frame_decoder_init(&d);
    for (size_t i = 0; i < size; ++i) push_and_check(&d, data[i]);
    valid_frame_still_decodes(&d);
    check_radio_body(data, size);
}

#else
// ---- structured mode ----------------------------------------------------------------------------

void push_frame_record(FrameDecoder* d, uint8_t version, uint8_t id, const uint8_t* payload, size_t len) {
    uint8_t frame[MAX_ENCODED_FRAME + 8];
    size_t nf = 0;
    const Status enc = frame_encode_raw(version, id, payload, len, frame, sizeof frame, &nf);
    if (len > MAX_PAYLOAD) {
        REQUIRE(enc == STATUS_ERR_OVERSIZE && nf == 0u);
        return;
    }
    REQUIRE(enc == STATUS_OK && nf == len + FRAME_OVERHEAD + 2u && nf <= MAX_ENCODED_FRAME);
    for (size_t i = 0; i + 1u < nf; ++i) REQUIRE(frame[i] != FRAME_DELIMITER);
    REQUIRE(frame[nf - 1u] == FRAME_DELIMITER);

    const size_t size = serial_payload_size(id);
    Status expect = STATUS_OK;
    if (version != PROTOCOL_VERSION) {
        expect = STATUS_ERR_VERSION;
    } else if (size == 0u) {
        expect = STATUS_ERR_UNKNOWN_ID;
    } else if (len != size) {
        expect = STATUS_ERR_LENGTH;
    }
    push_and_check(d, FRAME_DELIMITER);  // ends whatever came before
    for (size_t i = 0; i + 1u < nf; ++i) REQUIRE(push_and_check(d, frame[i]).st == STATUS_NEED_MORE);
    const Pushed p = push_and_check(d, frame[nf - 1u]);
    REQUIRE(p.st == expect);
    if (expect == STATUS_ERR_VERSION) REQUIRE(d->last_bad_version == version);
    if (expect == STATUS_OK) REQUIRE(p.id == id && p.len == len && memcmp(p.payload, payload, len) == 0);
}

void run(const uint8_t* data, size_t size) {
    FrameDecoder d;
    frame_decoder_init(&d);
    size_t i = 0;
    while (i < size) {
        const uint8_t tag = data[i++];
        if (tag & 0x80u) {
            const size_t n = static_cast<size_t>(tag & 0x3Fu) + 1u;
            for (size_t k = 0; k < n && i < size; ++k) push_and_check(&d, data[i++]);
            continue;
        }
        uint8_t version = PROTOCOL_VERSION;
        if (tag & 0x40u) {
            if (i >= size) break;
            version = data[i++];
        }
        if (i >= size) break;
        const uint8_t id = data[i++];
        size_t len = tag & 0x3Fu;
        if (len == 0x3Fu) len = serial_payload_size(id);
        if (len > size - i) len = size - i;
        push_frame_record(&d, version, id, data + i, len);
        i += len;
    }
    valid_frame_still_decodes(&d);
}
#endif

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    run(data, size);
    return 0;
}
