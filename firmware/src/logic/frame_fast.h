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
// byte's `room != MAX_ENCODED_FRAME - 1` (enc_len != 0) is frame_decoder_push's `enc_len > 1`
// tested before its increment.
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

// CRC-16/IBM-3740 by table (one 512-byte table in flash on the AVR: ~12 cycles a byte against
// ~30 for avr-libc's _crc_xmodem_update with its call): crc' = (crc << 8) ^ T[(crc >> 8) ^ b],
// T[i] = CRC_T[i] << 8 | CRC_T[256 + i].  tests/test_v2_fastpath.cpp checks it against
// detail::crc16_update for every (crc, byte) pair class.
#if defined(__AVR__)
#include <avr/pgmspace.h>
#define DAFTC_CRC_TABLE_ATTR PROGMEM
#define DAFTC_CRC_TABLE_READ(i) pgm_read_byte(&CRC_T[(i)])
#else
#define DAFTC_CRC_TABLE_ATTR
#define DAFTC_CRC_TABLE_READ(i) (CRC_T[(i)])
#endif
static const uint8_t CRC_T[512] DAFTC_CRC_TABLE_ATTR = {
    0x00, 0x10, 0x20, 0x30, 0x40, 0x50, 0x60, 0x70, 0x81, 0x91, 0xA1, 0xB1, 0xC1, 0xD1, 0xE1, 0xF1,
    0x12, 0x02, 0x32, 0x22, 0x52, 0x42, 0x72, 0x62, 0x93, 0x83, 0xB3, 0xA3, 0xD3, 0xC3, 0xF3, 0xE3,
    0x24, 0x34, 0x04, 0x14, 0x64, 0x74, 0x44, 0x54, 0xA5, 0xB5, 0x85, 0x95, 0xE5, 0xF5, 0xC5, 0xD5,
    0x36, 0x26, 0x16, 0x06, 0x76, 0x66, 0x56, 0x46, 0xB7, 0xA7, 0x97, 0x87, 0xF7, 0xE7, 0xD7, 0xC7,
    0x48, 0x58, 0x68, 0x78, 0x08, 0x18, 0x28, 0x38, 0xC9, 0xD9, 0xE9, 0xF9, 0x89, 0x99, 0xA9, 0xB9,
    0x5A, 0x4A, 0x7A, 0x6A, 0x1A, 0x0A, 0x3A, 0x2A, 0xDB, 0xCB, 0xFB, 0xEB, 0x9B, 0x8B, 0xBB, 0xAB,
    0x6C, 0x7C, 0x4C, 0x5C, 0x2C, 0x3C, 0x0C, 0x1C, 0xED, 0xFD, 0xCD, 0xDD, 0xAD, 0xBD, 0x8D, 0x9D,
    0x7E, 0x6E, 0x5E, 0x4E, 0x3E, 0x2E, 0x1E, 0x0E, 0xFF, 0xEF, 0xDF, 0xCF, 0xBF, 0xAF, 0x9F, 0x8F,
    0x91, 0x81, 0xB1, 0xA1, 0xD1, 0xC1, 0xF1, 0xE1, 0x10, 0x00, 0x30, 0x20, 0x50, 0x40, 0x70, 0x60,
    0x83, 0x93, 0xA3, 0xB3, 0xC3, 0xD3, 0xE3, 0xF3, 0x02, 0x12, 0x22, 0x32, 0x42, 0x52, 0x62, 0x72,
    0xB5, 0xA5, 0x95, 0x85, 0xF5, 0xE5, 0xD5, 0xC5, 0x34, 0x24, 0x14, 0x04, 0x74, 0x64, 0x54, 0x44,
    0xA7, 0xB7, 0x87, 0x97, 0xE7, 0xF7, 0xC7, 0xD7, 0x26, 0x36, 0x06, 0x16, 0x66, 0x76, 0x46, 0x56,
    0xD9, 0xC9, 0xF9, 0xE9, 0x99, 0x89, 0xB9, 0xA9, 0x58, 0x48, 0x78, 0x68, 0x18, 0x08, 0x38, 0x28,
    0xCB, 0xDB, 0xEB, 0xFB, 0x8B, 0x9B, 0xAB, 0xBB, 0x4A, 0x5A, 0x6A, 0x7A, 0x0A, 0x1A, 0x2A, 0x3A,
    0xFD, 0xED, 0xDD, 0xCD, 0xBD, 0xAD, 0x9D, 0x8D, 0x7C, 0x6C, 0x5C, 0x4C, 0x3C, 0x2C, 0x1C, 0x0C,
    0xEF, 0xFF, 0xCF, 0xDF, 0xAF, 0xBF, 0x8F, 0x9F, 0x6E, 0x7E, 0x4E, 0x5E, 0x2E, 0x3E, 0x0E, 0x1E,
    0x00, 0x21, 0x42, 0x63, 0x84, 0xA5, 0xC6, 0xE7, 0x08, 0x29, 0x4A, 0x6B, 0x8C, 0xAD, 0xCE, 0xEF,
    0x31, 0x10, 0x73, 0x52, 0xB5, 0x94, 0xF7, 0xD6, 0x39, 0x18, 0x7B, 0x5A, 0xBD, 0x9C, 0xFF, 0xDE,
    0x62, 0x43, 0x20, 0x01, 0xE6, 0xC7, 0xA4, 0x85, 0x6A, 0x4B, 0x28, 0x09, 0xEE, 0xCF, 0xAC, 0x8D,
    0x53, 0x72, 0x11, 0x30, 0xD7, 0xF6, 0x95, 0xB4, 0x5B, 0x7A, 0x19, 0x38, 0xDF, 0xFE, 0x9D, 0xBC,
    0xC4, 0xE5, 0x86, 0xA7, 0x40, 0x61, 0x02, 0x23, 0xCC, 0xED, 0x8E, 0xAF, 0x48, 0x69, 0x0A, 0x2B,
    0xF5, 0xD4, 0xB7, 0x96, 0x71, 0x50, 0x33, 0x12, 0xFD, 0xDC, 0xBF, 0x9E, 0x79, 0x58, 0x3B, 0x1A,
    0xA6, 0x87, 0xE4, 0xC5, 0x22, 0x03, 0x60, 0x41, 0xAE, 0x8F, 0xEC, 0xCD, 0x2A, 0x0B, 0x68, 0x49,
    0x97, 0xB6, 0xD5, 0xF4, 0x13, 0x32, 0x51, 0x70, 0x9F, 0xBE, 0xDD, 0xFC, 0x1B, 0x3A, 0x59, 0x78,
    0x88, 0xA9, 0xCA, 0xEB, 0x0C, 0x2D, 0x4E, 0x6F, 0x80, 0xA1, 0xC2, 0xE3, 0x04, 0x25, 0x46, 0x67,
    0xB9, 0x98, 0xFB, 0xDA, 0x3D, 0x1C, 0x7F, 0x5E, 0xB1, 0x90, 0xF3, 0xD2, 0x35, 0x14, 0x77, 0x56,
    0xEA, 0xCB, 0xA8, 0x89, 0x6E, 0x4F, 0x2C, 0x0D, 0xE2, 0xC3, 0xA0, 0x81, 0x66, 0x47, 0x24, 0x05,
    0xDB, 0xFA, 0x99, 0xB8, 0x5F, 0x7E, 0x1D, 0x3C, 0xD3, 0xF2, 0x91, 0xB0, 0x57, 0x76, 0x15, 0x34,
    0x4C, 0x6D, 0x0E, 0x2F, 0xC8, 0xE9, 0x8A, 0xAB, 0x44, 0x65, 0x06, 0x27, 0xC0, 0xE1, 0x82, 0xA3,
    0x7D, 0x5C, 0x3F, 0x1E, 0xF9, 0xD8, 0xBB, 0x9A, 0x75, 0x54, 0x37, 0x16, 0xF1, 0xD0, 0xB3, 0x92,
    0x2E, 0x0F, 0x6C, 0x4D, 0xAA, 0x8B, 0xE8, 0xC9, 0x26, 0x07, 0x64, 0x45, 0xA2, 0x83, 0xE0, 0xC1,
    0x1F, 0x3E, 0x5D, 0x7C, 0x9B, 0xBA, 0xD9, 0xF8, 0x17, 0x36, 0x55, 0x74, 0x93, 0xB2, 0xD1, 0xF0,
};

// One byte into the CRC register held as its two bytes.
inline void crc_table_update(uint8_t* hi, uint8_t* lo, uint8_t b) {
    const uint8_t idx = static_cast<uint8_t>(*hi ^ b);
    *hi = static_cast<uint8_t>(*lo ^ DAFTC_CRC_TABLE_READ(idx));
    *lo = DAFTC_CRC_TABLE_READ(256u + idx);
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

namespace run_detail {

// The inline part of decode_run: data and COBS code bytes, the state in registers, what
// frame_decoder_push does for a non-zero byte below the oversize limit; returns how many of
// p[0 .. n) it took (it stops before a delimiter, at the oversize limit, or when discarding).
// buf has room by I2 (raw_len < enc_len <= MAX_ENCODED_FRAME - 1 = MAX_RAW_FRAME + 1 before a
// byte that stores: a data byte has enc_len >= 1, a code byte stores only when enc_len >= 1).
// A leaf (no calls, out of line): its registers are not on the stack under handle_frame.
__attribute__((noinline)) inline uint8_t fast(RunDecoder* r, const uint8_t* p, uint8_t n) {
    FrameDecoder* d = &r->d;
    if (d->discarding != 0u) return 0u;
    const uint8_t* q = p;
    const uint8_t* const end = p + n;
    uint8_t* const buf = d->buf;
    uint8_t* o = buf + d->raw_len;
    uint8_t room = static_cast<uint8_t>(MAX_ENCODED_FRAME - 1u - d->enc_len);
    uint8_t left = d->block_left;
    uint8_t zp = d->zero_pending;
    uint8_t hi = static_cast<uint8_t>(r->crc >> 8);
    uint8_t lo = static_cast<uint8_t>(r->crc);
    while (q != end) {
        const uint8_t b = *q;
        if (b == FRAME_DELIMITER || room == 0u) break;
        ++q;
        if (left != 0u) {
            *o++ = b;
            crc_table_update(&hi, &lo, b);
            --left;
        } else {  // a COBS code: the previous block's implied zero, if any
            if (zp != 0u && room != MAX_ENCODED_FRAME - 1u) {  // enc_len != 0
                *o++ = 0u;
                crc_table_update(&hi, &lo, 0u);
            }
            left = static_cast<uint8_t>(b - 1u);
            zp = b != 0xFFu ? 1u : 0u;
        }
        --room;
    }
    const uint8_t took = static_cast<uint8_t>(q - p);
    d->raw_len = static_cast<uint8_t>(o - buf);
    d->enc_len = static_cast<uint8_t>(d->enc_len + took);
    d->block_left = left;
    d->zero_pending = zp;
    r->crc = static_cast<uint16_t>((static_cast<uint16_t>(hi) << 8) | lo);
    return took;
}

}  // namespace run_detail

// Pushes bytes p[0 .. n) until one of them ends with a status other than STATUS_NEED_MORE (a
// frame, or an error the decoder has counted): returns how many bytes it took (that byte
// included) and that status in *st, or n and STATUS_NEED_MORE.  Outputs as frame_decoder_push's
// (written only on STATUS_OK; the payload stays valid until the next byte is pushed).
inline uint8_t decode_run(RunDecoder* r, const uint8_t* p, uint8_t n, Status* st, uint8_t* msg_id,
                          const uint8_t** payload, size_t* payload_len) {
    uint8_t i = 0u;
    while (i < n) {
        i = static_cast<uint8_t>(i + run_detail::fast(r, p + i, static_cast<uint8_t>(n - i)));
        if (i >= n) break;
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
