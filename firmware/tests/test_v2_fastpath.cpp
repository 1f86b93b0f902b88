// test_v2_fastpath.cpp: the gateway's fast paths of radio schedule v2 against the generated codec
// they replace: the same bytes out, the same verdicts, for random and hostile input.
#include <string.h>

#include "check.h"
#include "radio_v2.h"

using namespace daftc;
using namespace daftc::fw;
using namespace daftc::fw::v2;

namespace {

uint32_t g_rng = 12345u;
uint8_t rnd() {
    g_rng = g_rng * 1103515245u + 12345u;
    return static_cast<uint8_t>(g_rng >> 16);
}

}  // namespace

TEST(v2_uplink_frame_matches_the_codec) {
    // uplink_to_serial + frame_encode (the reference) vs uplink_frame, on 3000 random UPLINKs:
    // a third of the bytes zero (COBS blocks), every status value, some with the wrong robot,
    // id or length
    int ok = 0, refused = 0;
    for (int k = 0; k < 3000; ++k) {
        uint8_t body[RADIO_MAX_PAYLOAD];
        for (uint8_t i = 0; i < sizeof body; ++i) body[i] = (rnd() % 3u) == 0u ? 0u : rnd();
        body[0] = MSG_UPLINK;
        body[1] = static_cast<uint8_t>(rnd() % 32u);
        uint8_t expected = body[1];
        uint8_t len = UPLINK_SIZE;
        switch (rnd() % 8u) {
            case 0: expected = static_cast<uint8_t>((body[1] + 1u) % 32u); break;
            case 1: body[0] = static_cast<uint8_t>(rnd() | 1u); break;  // any id (0x15 rarely)
            case 2: len = static_cast<uint8_t>(rnd() % 33u); break;
            default: break;
        }
        uint8_t payload[TELEMETRY_V2_PAYLOAD];
        const Status ref_st = uplink_to_serial(body, len, expected, payload, sizeof payload);
        uint8_t ref[MAX_ENCODED_FRAME];
        size_t ref_n = 0u;
        if (ref_st == STATUS_OK) {
            CHECK_EQ(frame_encode(MSG_TELEMETRY_V2, payload, sizeof payload, ref, sizeof ref, &ref_n),
                     STATUS_OK);
        }
        uint8_t fast[UPLINK_FRAME_MAX];
        Status why = STATUS_ERR_BUFFER;
        const uint8_t n = uplink_frame(body, len, expected, fast, sizeof fast, &why);
        CHECK_EQ(why, ref_st);
        if (ref_st == STATUS_OK) {
            ++ok;
            CHECK_EQ(n, ref_n);
            CHECK(memcmp(fast, ref, ref_n) == 0);
        } else {
            ++refused;
            CHECK_EQ(n, 0);
        }
    }
    CHECK(ok > 1000);
    CHECK(refused > 500);
    // a buffer too small is refused, not overrun
    uint8_t body[UPLINK_SIZE] = {MSG_UPLINK, 3};
    uint8_t small[UPLINK_FRAME_MAX - 1u];
    Status why = STATUS_OK;
    CHECK_EQ(uplink_frame(body, UPLINK_SIZE, 3, small, sizeof small, &why), 0);
    CHECK_EQ(why, STATUS_ERR_BUFFER);
    CHECK_EQ(uplink_frame(nullptr, UPLINK_SIZE, 3, small, sizeof small, &why), 0);
}

TEST(v2_uplink_frame_status_reserved_bit_is_refused) {
    uint8_t body[UPLINK_SIZE];
    memset(body, 0, sizeof body);
    body[0] = MSG_UPLINK;
    body[1] = 7;
    uint8_t out[UPLINK_FRAME_MAX];
    Status why = STATUS_OK;
    for (int s = 0; s < 256; ++s) {
        body[1 + TELEMETRY_FIELDS] = static_cast<uint8_t>(s);
        const uint8_t n = uplink_frame(body, UPLINK_SIZE, 7, out, sizeof out, &why);
        CHECK_EQ(n == 0u, (s & 0x80) != 0);
        CHECK_EQ(why, (s & 0x80) != 0 ? STATUS_ERR_RANGE : STATUS_OK);
    }
}

// ---- the decoder's fast path (frame_fast.h) ------------------------------------------------------
#include "frame_fast.h"

namespace {

bool same_decoder(const FrameDecoder& a, const FrameDecoder& b) {
    if (a.raw_len != b.raw_len || a.enc_len != b.enc_len || a.block_left != b.block_left ||
        a.zero_pending != b.zero_pending || a.discarding != b.discarding ||
        a.last_bad_version != b.last_bad_version) {
        return false;
    }
    if (memcmp(a.buf, b.buf, a.raw_len) != 0) return false;
    const DecoderCounters& x = a.counters;
    const DecoderCounters& y = b.counters;
    return x.frames == y.frames && x.cobs == y.cobs && x.oversize == y.oversize && x.crc == y.crc &&
           x.truncated == y.truncated && x.version == y.version && x.unknown_id == y.unknown_id &&
           x.bad_length == y.bad_length;
}

}  // namespace

TEST(v2_push_fast_is_frame_decoder_push_byte_for_byte) {
    // a stream of good COMMAND_BATCH / ESTOP frames, each possibly corrupted (a flipped byte, a
    // dropped byte, a zero inserted, a truncation), runs of garbage and of non-zero bytes past
    // the oversize limit, idle zeros: both decoders see every byte; after each one their
    // statuses, outputs, state and counters are equal
    FrameDecoder ref, fast;
    frame_decoder_init(&ref);
    frame_decoder_init(&fast);
    g_rng = 777u;
    int good = 0, bytes = 0;
    for (int k = 0; k < 1500; ++k) {
        uint8_t f[MAX_ENCODED_FRAME + 80];
        size_t n = 0u;
        const uint8_t kind = static_cast<uint8_t>(rnd() % 10u);
        if (kind < 6u) {
            uint8_t p[COMMAND_BATCH_PAYLOAD_SIZE];
            for (uint8_t i = 0; i < sizeof p; ++i) p[i] = (rnd() % 4u) == 0u ? 0u : rnd();
            size_t w = 0u;
            CHECK_EQ(frame_encode(MSG_COMMAND_BATCH, p, sizeof p, f, sizeof f, &w), STATUS_OK);
            n = w;
            const uint8_t harm = static_cast<uint8_t>(rnd() % 8u);
            if (harm == 0u) f[rnd() % (n - 1u)] ^= static_cast<uint8_t>(1u << (rnd() % 8u));
            if (harm == 1u) n = static_cast<size_t>(rnd() % n);                  // truncated
            if (harm == 2u) f[rnd() % (n - 1u)] = 0u;                             // a zero inside
            if (harm == 3u) {                                                     // a byte dropped
                const size_t at = rnd() % (n - 1u);
                memmove(f + at, f + at + 1u, n - at - 1u);
                --n;
            }
        } else if (kind < 8u) {
            n = static_cast<size_t>(rnd() % 40u);
            for (size_t i = 0; i < n; ++i) f[i] = rnd();
            if ((rnd() & 1u) != 0u) f[n++] = 0u;  // ... mostly ended by a delimiter
        } else if (kind == 8u) {
            n = MAX_ENCODED_FRAME + static_cast<size_t>(rnd() % 60u);  // oversize, no zero
            for (size_t i = 0; i < n; ++i) f[i] = static_cast<uint8_t>(rnd() | 1u);
            f[n++] = 0u;
        } else {
            n = static_cast<size_t>(1u + rnd() % 3u);
            memset(f, 0, n);
        }
        for (size_t i = 0; i < n; ++i) {
            uint8_t id_r = 0xEE, id_f = 0xEE;
            const uint8_t* p_r = nullptr;
            const uint8_t* p_f = nullptr;
            size_t l_r = 999u, l_f = 999u;
            const Status a = frame_decoder_push(&ref, f[i], &id_r, &p_r, &l_r);
            const Status b = push_fast(&fast, f[i], &id_f, &p_f, &l_f);
            ++bytes;
            CHECK_EQ(a, b);
            CHECK_EQ(id_r, id_f);
            CHECK_EQ(l_r, l_f);
            CHECK_EQ(p_r == nullptr, p_f == nullptr);
            if (p_r != nullptr && p_f != nullptr) {
                CHECK_EQ(p_r - ref.buf, p_f - fast.buf);
                CHECK(memcmp(p_r, p_f, l_r) == 0);
            }
            if (a == STATUS_OK) ++good;
            if (!same_decoder(ref, fast)) {
                CHECK(same_decoder(ref, fast));
                return;
            }
        }
    }
    CHECK(good > 300);
    CHECK(ref.counters.oversize > 10u && ref.counters.crc > 10u && ref.counters.cobs > 10u);
    CHECK(bytes > 50000);
}

namespace {

// COBS + delimiter of raw[0..n) (a frame as frame_encode makes it, but over any raw bytes).
size_t cobs_frame(const uint8_t* raw, size_t n, uint8_t* enc) {
    size_t m = 0u, code_at = m++;
    uint8_t code = 1u;
    for (size_t i = 0; i < n; ++i) {
        if (raw[i] == 0u) {
            enc[code_at] = code;
            code_at = m++;
            code = 1u;
        } else {
            enc[m++] = raw[i];
            if (++code == 0xFFu) {
                enc[code_at] = code;
                code_at = m++;
                code = 1u;
            }
        }
    }
    enc[code_at] = code;
    enc[m++] = 0u;
    return m;
}

// One hostile stream of frames (the same mix as above), appended to s; returns its length.
size_t hostile_stream(uint8_t* s, size_t cap) {
    size_t n = 0u;
    while (n + MAX_ENCODED_FRAME + 90u < cap) {
        uint8_t* f = s + n;
        size_t m = 0u;
        const uint8_t kind = static_cast<uint8_t>(rnd() % 10u);
        if (kind < 6u) {
            uint8_t p[COMMAND_BATCH_PAYLOAD_SIZE];
            const uint8_t zeros = static_cast<uint8_t>(2u + rnd() % 4u);  // 1/2 .. 1/5 zero bytes
            for (uint8_t i = 0; i < sizeof p; ++i) p[i] = (rnd() % zeros) == 0u ? 0u : rnd();
            size_t w = 0u;
            const uint8_t id = (rnd() % 4u) == 0u ? MSG_ESTOP : MSG_COMMAND_BATCH;
            const size_t pl = id == MSG_ESTOP ? ESTOP_PAYLOAD_SIZE : sizeof p;
            CHECK_EQ(frame_encode(id, p, pl, f, MAX_ENCODED_FRAME + 80u, &w), STATUS_OK);
            m = w;
            const uint8_t harm = static_cast<uint8_t>(rnd() % 8u);
            if (harm == 0u) f[rnd() % (m - 1u)] ^= static_cast<uint8_t>(1u << (rnd() % 8u));
            if (harm == 1u) m = static_cast<size_t>(rnd() % m);                  // truncated
            if (harm == 2u) f[rnd() % (m - 1u)] = 0u;                             // a zero inside
            if (harm == 3u) {                                                     // a byte dropped
                const size_t at = rnd() % (m - 1u);
                memmove(f + at, f + at + 1u, m - at - 1u);
                --m;
            }
            if (harm == 4u || harm == 5u) {  // good CRC, but another version / id / length
                uint8_t raw[MAX_RAW_FRAME];
                const size_t len = harm == 5u ? 2u + rnd() % 50u : 2u + pl;
                raw[0] = harm == 4u ? static_cast<uint8_t>(rnd()) : PROTOCOL_VERSION;
                raw[1] = harm == 5u && (rnd() & 1u) != 0u ? static_cast<uint8_t>(rnd()) : id;
                for (size_t i = 2; i < len; ++i) raw[i] = (rnd() % zeros) == 0u ? 0u : rnd();
                const uint16_t c = crc16(raw, len);
                raw[len] = static_cast<uint8_t>(c >> 8);
                raw[len + 1u] = static_cast<uint8_t>(c);
                m = cobs_frame(raw, len + 2u, f);
            }
        } else if (kind < 8u) {
            m = static_cast<size_t>(rnd() % 40u);
            for (size_t i = 0; i < m; ++i) f[i] = rnd();
            if ((rnd() & 1u) != 0u) f[m++] = 0u;
        } else if (kind == 8u) {
            m = MAX_ENCODED_FRAME + static_cast<size_t>(rnd() % 60u);  // oversize, no zero
            for (size_t i = 0; i < m; ++i) f[i] = static_cast<uint8_t>(rnd() | 1u);
            if ((rnd() % 3u) == 0u) f[m - 2u] = 0xFFu;
            f[m++] = 0u;
        } else {
            m = static_cast<size_t>(1u + rnd() % 3u);
            memset(f, 0, m);
        }
        n += m;
    }
    return n;
}

}  // namespace

TEST(v2_decode_run_is_frame_decoder_push_byte_for_byte) {
    // The gateway's drain path: the stream cut into runs of random length (1..255, as the UART
    // ring hands them out), each run fed to decode_run until it is used up; the reference pushes
    // the same bytes one at a time.  After every decode_run: it took exactly the bytes up to the
    // first non-NEED_MORE status of the reference, with the same status and outputs, the decoder
    // state and counters equal, and the running CRC = crc16 of the bytes in buf.
    static uint8_t s[60000];
    for (uint32_t seed = 1u; seed <= 6u; ++seed) {
        g_rng = 4242u * seed;
        const size_t total = hostile_stream(s, sizeof s);
        FrameDecoder ref;
        frame_decoder_init(&ref);
        RunDecoder fast;
        run_decoder_init(&fast);
        size_t at = 0u;
        int frames = 0, errors = 0;
        while (at < total) {
            size_t run = 1u + rnd() % ((seed & 1u) != 0u ? 255u : 7u);
            if (run > total - at) run = total - at;
            size_t used = 0u;
            while (used < run) {
                uint8_t id_f = 0xEE;
                const uint8_t* p_f = nullptr;
                size_t l_f = 999u;
                Status st = STATUS_ERR_BUFFER;
                const uint8_t k = decode_run(&fast, s + at + used, static_cast<uint8_t>(run - used),
                                             &st, &id_f, &p_f, &l_f);
                CHECK(k >= 1u && k <= run - used);
                // the reference over the same k bytes: NEED_MORE up to the last, which gives st
                Status a = STATUS_NEED_MORE;
                uint8_t id_r = 0xEE;
                const uint8_t* p_r = nullptr;
                size_t l_r = 999u;
                for (uint8_t j = 0; j < k; ++j) {
                    a = frame_decoder_push(&ref, s[at + used + j], &id_r, &p_r, &l_r);
                    if (j + 1u < k && a != STATUS_NEED_MORE) {
                        CHECK_EQ(a, STATUS_NEED_MORE);
                        return;
                    }
                }
                CHECK_EQ(a, st);
                CHECK_EQ(id_r, id_f);
                CHECK_EQ(l_r, l_f);
                CHECK_EQ(p_r == nullptr, p_f == nullptr);
                if (p_r != nullptr && p_f != nullptr) {
                    CHECK_EQ(p_r - ref.buf, p_f - fast.d.buf);
                    CHECK(memcmp(p_r, p_f, l_r) == 0);
                }
                if (st == STATUS_OK) ++frames;
                if (st != STATUS_OK && st != STATUS_NEED_MORE) ++errors;
                if (st == STATUS_NEED_MORE) CHECK_EQ(k, run - used);  // a run ends only at its end
                if (!same_decoder(ref, fast.d) || fast.crc != crc16(ref.buf, ref.raw_len)) {
                    CHECK(same_decoder(ref, fast.d));
                    CHECK_EQ(fast.crc, crc16(ref.buf, ref.raw_len));
                    return;
                }
                used += k;
            }
            at += run;
        }
        CHECK(frames > 150);
        CHECK(errors > 500);
        const DecoderCounters& c = ref.counters;
    CHECK(c.oversize > 5u && c.crc > 10u && c.cobs > 10u && c.truncated > 2u && c.version > 20u &&
          c.unknown_id > 20u && c.bad_length > 20u);
    }
}

TEST(v2_decode_run_crc_residue_is_the_crc_check) {
    // a good frame whose CRC bytes are wrong in every single bit is refused (CRC counted), and
    // the same frame with the right CRC passes: the residue test is not weaker than the compare
    uint8_t p[COMMAND_BATCH_PAYLOAD_SIZE];
    for (uint8_t i = 0; i < sizeof p; ++i) p[i] = static_cast<uint8_t>(i * 7u + 1u);
    uint8_t raw[COMMAND_BATCH_PAYLOAD_SIZE + FRAME_OVERHEAD];
    raw[0] = PROTOCOL_VERSION;
    raw[1] = MSG_COMMAND_BATCH;
    memcpy(raw + 2, p, sizeof p);
    const uint16_t c = crc16(raw, sizeof raw - 2u);
    for (int bit = -1; bit < 16; ++bit) {
        const uint16_t sent = bit < 0 ? c : static_cast<uint16_t>(c ^ (1u << bit));
        raw[sizeof raw - 2u] = static_cast<uint8_t>(sent >> 8);
        raw[sizeof raw - 1u] = static_cast<uint8_t>(sent);
        uint8_t enc[MAX_ENCODED_FRAME + 2];
        const size_t n = cobs_frame(raw, sizeof raw, enc);
        RunDecoder r;
        run_decoder_init(&r);
        Status st = STATUS_NEED_MORE;
        uint8_t id = 0u;
        const uint8_t* out = nullptr;
        size_t len = 0u;
        const uint8_t k = decode_run(&r, enc, static_cast<uint8_t>(n), &st, &id, &out, &len);
        CHECK_EQ(k, n);
        CHECK_EQ(st, bit < 0 ? STATUS_OK : STATUS_ERR_CRC);
        CHECK_EQ(r.d.counters.crc, bit < 0 ? 0u : 1u);
        CHECK_EQ(r.crc, CRC16_INIT);  // restarted for the next frame
    }
}

TEST(v2_crc_table_is_the_crc) {
    // the table update against the bitwise one for every byte from 64 register values (each of
    // the table's 256 rows is reached through (crc >> 8) ^ b), and crc16("123456789")
    uint16_t c = 0x1D0Fu;
    for (int k = 0; k < 64; ++k) {
        c = static_cast<uint16_t>(c * 40503u + 1u);
        for (int b = 0; b < 256; ++b) {
            uint8_t hi = static_cast<uint8_t>(c >> 8), lo = static_cast<uint8_t>(c);
            crc_table_update(&hi, &lo, static_cast<uint8_t>(b));
            const uint16_t want = detail::crc16_update(c, static_cast<uint8_t>(b));
            if (((hi << 8) | lo) != want) {
                CHECK_EQ((hi << 8) | lo, want);
                return;
            }
        }
    }
    uint8_t hi = 0xFFu, lo = 0xFFu;
    const char* s = "123456789";
    for (int i = 0; s[i] != 0; ++i) crc_table_update(&hi, &lo, static_cast<uint8_t>(s[i]));
    CHECK_EQ((hi << 8) | lo, CRC16_CHECK);
}
