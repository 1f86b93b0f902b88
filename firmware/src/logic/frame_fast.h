// frame_fast.h: the gateway's fast path in front of the generated frame decoder (issue 14).
//
// frame_decoder_push (protocol/cpp/daftc_protocol.h) is one out-of-line call per received byte on
// the AVR (it saves and restores 16 registers: ~165 cycles a byte, measured by `make cycles`,
// v2_decoder_push_batch_frame), and its delimiter runs a CRC-16 over the whole frame (~41 cycles a
// byte: 2 400 cycles for a COMMAND_BATCH, all of it on the command -> PWM path).  16 robots'
// COMMAND_BATCH frames are 252 bytes a tick.
//
// push_fast: one byte.  Most bytes are data bytes inside a COBS block, for which
// frame_decoder_push does only
//     ++enc_len; buf[raw_len++] = byte; --block_left; return STATUS_NEED_MORE;
// push_fast does exactly that inline when every condition frame_decoder_push checks before it
// holds (not a delimiter, not discarding, below the oversize limit, inside a block, room in buf),
// and hands every other byte (delimiters, COBS codes, errors, limits) to frame_decoder_push.
//
// decode_run (the gateway's drain path since the fourth round): a whole run of received bytes,
// read in place from the UART ring, with the decoder's state in registers for the run (data and
// COBS code bytes inline: a third of a COMMAND_BATCH's bytes are codes with zero tags) and the
// CRC-16 folded in as each raw byte is stored (RunDecoder::crc), so that the delimiter checks a
// residue (CRC over the frame including its own CRC bytes is 0 exactly when the CRC matches,
// CRC-16/IBM-3740 having no reflection and no xorout) instead of running the CRC again.  COBS
// codes and every limit or error still go through frame_decoder_push, and the delimiter through
// finish() below, which checks in the generated order with the generated counters.  The code
// byte's `enc != 0` is frame_decoder_push's `enc_len > 1` tested before its increment.
//
// So the decoder's state, outputs and counters are the generated decoder's, byte for byte
// (tests/test_v2_fastpath.cpp checks both paths on random and hostile streams).
#ifndef DAFTC_FW_FRAME_FAST_H
#define DAFTC_FW_FRAME_FAST_H

#include "daftc_protocol.h"

namespace daftc {
namespace fw {

inline Status push_fast(FrameDecoder* d, uint8_t byte, uint8_t* msg_id, const uint8_t** payload,
                        size_t* payload_len) {
    if (byte != FRAME_DELIMITER && d->block_left != 0u && d->discarding == 0u &&
        d->enc_len < MAX_ENCODED_FRAME - 1u && d->raw_len < MAX_RAW_FRAME) {
        ++d->enc_len;
        d->buf[d->raw_len++] = byte;
        --d->block_left;
        return STATUS_NEED_MORE;
    }
    return frame_decoder_push(d, byte, msg_id, payload, payload_len);
}

// The generated FrameDecoder plus the running CRC-16 of d.buf[0 .. d.raw_len).
struct RunDecoder {
    FrameDecoder d;
    uint16_t crc;
};

inline void run_decoder_init(RunDecoder* r) {
    frame_decoder_init(&r->d);
    r->crc = CRC16_INIT;
}

namespace run_detail {

// detail::frame_decoder_finish with the CRC check on the residue (same order, same counters).
inline Status finish(RunDecoder* r, uint8_t* msg_id, const uint8_t** payload, size_t* payload_len) {
    FrameDecoder* d = &r->d;
    const size_t n = d->raw_len;
    const uint8_t left = d->block_left;
    const uint16_t residue = r->crc;
    detail::frame_decoder_restart(d);
    r->crc = CRC16_INIT;
    DecoderCounters& c = d->counters;
    if (left != 0u) return detail::count(&c.cobs, STATUS_ERR_COBS);
    if (n < FRAME_OVERHEAD) return detail::count(&c.truncated, STATUS_ERR_TRUNCATED);
    if (residue != 0u) return detail::count(&c.crc, STATUS_ERR_CRC);
    if (d->buf[0] != PROTOCOL_VERSION) {
        d->last_bad_version = d->buf[0];
        return detail::count(&c.version, STATUS_ERR_VERSION);
    }
    const size_t size = serial_payload_size(d->buf[1]);
    if (size == 0u) return detail::count(&c.unknown_id, STATUS_ERR_UNKNOWN_ID);
    if (n - FRAME_OVERHEAD != size) return detail::count(&c.bad_length, STATUS_ERR_LENGTH);
    if (msg_id == nullptr || payload == nullptr || payload_len == nullptr) {
        return STATUS_ERR_BUFFER;  // a good frame, but nowhere to put it
    }
    *msg_id = d->buf[1];
    *payload = d->buf + 2;
    *payload_len = size;
    return detail::count(&c.frames, STATUS_OK);
}

// Every byte the run loop does not take inline: frame_decoder_push, with the CRC kept up.
__attribute__((noinline)) inline Status slow(RunDecoder* r, uint8_t byte, uint8_t* msg_id,
                                             const uint8_t** payload, size_t* payload_len) {
    FrameDecoder* d = &r->d;
    if (byte == FRAME_DELIMITER) {
        if (d->discarding != 0u || d->enc_len == 0u) {  // end of a counted oversize, or idle fill
            detail::frame_decoder_restart(d);
            r->crc = CRC16_INIT;
            return STATUS_NEED_MORE;
        }
        return finish(r, msg_id, payload, payload_len);
    }
    const uint8_t before = d->raw_len;
    const Status st = frame_decoder_push(d, byte, msg_id, payload, payload_len);
    if (d->raw_len < before || st == STATUS_ERR_OVERSIZE) {
        r->crc = CRC16_INIT;  // restarted
    } else if (d->raw_len != before) {  // a COBS code stored the previous block's implied zero
        r->crc = detail::crc16_update(r->crc, d->buf[d->raw_len - 1u]);
    }
    return st;
}

}  // namespace run_detail

// Pushes bytes p[0 .. n) until one of them ends with a status other than STATUS_NEED_MORE (a
// frame, or an error the decoder has counted): returns how many bytes it took (that byte
// included) and that status in *st, or n and STATUS_NEED_MORE.  Outputs as frame_decoder_push's
// (written only on STATUS_OK; the payload stays valid until the next byte is pushed).
inline uint8_t decode_run(RunDecoder* r, const uint8_t* p, uint8_t n, Status* st, uint8_t* msg_id,
                          const uint8_t** payload, size_t* payload_len) {
    FrameDecoder* d = &r->d;
    uint8_t i = 0u;
    while (i < n) {
        if (d->discarding == 0u) {
            // data and COBS code bytes inline, the state in registers: what frame_decoder_push
            // does for a non-zero byte below the oversize limit with room in buf
            uint8_t raw = d->raw_len;
            uint8_t enc = d->enc_len;
            uint8_t left = d->block_left;
            uint8_t zp = d->zero_pending;
            uint16_t crc = r->crc;
            uint8_t* const buf = d->buf;
            while (i < n) {
                const uint8_t b = p[i];
                if (b == FRAME_DELIMITER || enc >= MAX_ENCODED_FRAME - 1u) break;
                if (left != 0u) {
                    if (raw >= MAX_RAW_FRAME) break;  // unreachable (I2); frame_decoder_push's bound
                    buf[raw++] = b;
                    crc = detail::crc16_update(crc, b);
                    --left;
                } else {  // a COBS code: the previous block's implied zero, if any
                    if (enc != 0u && zp != 0u) {
                        if (raw >= MAX_RAW_FRAME) break;  // unreachable (I2)
                        buf[raw++] = 0u;
                        crc = detail::crc16_update(crc, 0u);
                    }
                    left = static_cast<uint8_t>(b - 1u);
                    zp = b != 0xFFu ? 1u : 0u;
                }
                ++enc;
                ++i;
            }
            d->raw_len = raw;
            d->enc_len = enc;
            d->block_left = left;
            d->zero_pending = zp;
            r->crc = crc;
            if (i >= n) break;
        }
        // a delimiter, the oversize limit, or discarding: the generated decoder's path
        const Status s = run_detail::slow(r, p[i], msg_id, payload, payload_len);
        ++i;
        if (s != STATUS_NEED_MORE) {
            *st = s;
            return i;
        }
    }
    *st = STATUS_NEED_MORE;
    return n;
}

}  // namespace fw
}  // namespace daftc

#endif  // DAFTC_FW_FRAME_FAST_H
