// Golden-vector runner for the generated C++ codec (protocol/cpp/daftc_protocol.h).
//
// It parses no JSON: tests/protocol_cpp/test_vectors_cpp.py turns protocol/vectors/*.json into
// one command per line on stdin, and compares everything this program prints.  Hex strings are
// lower-case, "-" stands for no bytes.  Status names are the counter names of the vectors
// (ok, need_more, crc, cobs, oversize, truncated, version, unknown_id, bad_length, range, buffer).
//
//   SENC <NAME> <field>=<value> ...   fill a struct (bytesN values in hex), encode it
//       -> ENC <status> <payload_hex> <frame_hex>
//   SDEC <stream_hex>                 push every byte into a fresh FrameDecoder
//       -> for every push that is not need_more:  PUSH <status>
//          and after PUSH ok:  MSG <msg_id> <payload_hex>
//                              DEC <status of <message>_decode>
//          and after DEC ok:   FIELDS <field>=<value> ...
//                              REENC <payload_hex> <frame_hex>   (re-encoded from the struct)
//       -> COUNTERS frames=<n> cobs=<n> oversize=<n> crc=<n> truncated=<n> version=<n>
//                   unknown_id=<n> bad_length=<n>
//   RENC <NAME> <field>=<value> ...   -> ENC <status> <body_hex>
//   RDEC <body_hex> <robot>           radio_body_check, then <message>_radio_decode into a struct
//                                     whose robot field (if any) is preset to <robot>
//       -> CHECK <status>; after CHECK ok: DEC <status>; after DEC ok: FIELDS ... and
//          REENC <body_hex>
//   CONST  -> CONST protocol_version=<n> schema_hash=<n> max_payload=<n> max_raw_frame=<n>
//                   max_encoded_frame=<n> radio_max_payload=<n> radio_max_body=<n>
//                   radio_auth_trailer=<n> crc_check=<crc16 of "123456789">
// Every command's output ends with a line END.  Integers are printed in decimal.
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "daftc_protocol.h"

namespace {

const char* status_name(daftc::Status st) {
    switch (st) {
    case daftc::STATUS_OK: return "ok";
    case daftc::STATUS_NEED_MORE: return "need_more";
    case daftc::STATUS_ERR_CRC: return "crc";
    case daftc::STATUS_ERR_COBS: return "cobs";
    case daftc::STATUS_ERR_OVERSIZE: return "oversize";
    case daftc::STATUS_ERR_TRUNCATED: return "truncated";
    case daftc::STATUS_ERR_VERSION: return "version";
    case daftc::STATUS_ERR_UNKNOWN_ID: return "unknown_id";
    case daftc::STATUS_ERR_LENGTH: return "bad_length";
    case daftc::STATUS_ERR_RANGE: return "range";
    case daftc::STATUS_ERR_BUFFER: return "buffer";
    }
    return "invalid-status";
}

const size_t MAX_BYTES = 8192;

int hex_digit(char c) {
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
}

// Parses hex (or "-") into out; returns false on bad input.
bool parse_hex(const char* text, uint8_t* out, size_t cap, size_t* n) {
    *n = 0;
    if (strcmp(text, "-") == 0) return true;
    const size_t len = strlen(text);
    if (len % 2 != 0 || len / 2 > cap) return false;
    for (size_t i = 0; i < len; i += 2) {
        const int hi = hex_digit(text[i]);
        const int lo = hex_digit(text[i + 1]);
        if (hi < 0 || lo < 0) return false;
        out[(*n)++] = static_cast<uint8_t>(hi * 16 + lo);
    }
    return true;
}

void print_hex(const uint8_t* data, size_t n) {
    if (n == 0) {
        fputs("-", stdout);
        return;
    }
    for (size_t i = 0; i < n; ++i) printf("%02x", data[i]);
}

void fail(const char* what) {
    fprintf(stderr, "vector_runner: %s\n", what);
    exit(2);
}

// ---- per-message field access through the header's X-macros ----------------------------------

// Sets field `key` of m from `value`; false if the message has no such field or the value is bad.
#define RUNNER_SET_INT(f)                                                                    \
    if (strcmp(key, #f) == 0) {                                                              \
        char* end = nullptr;                                                                 \
        const long long v = strtoll(value, &end, 10);                                        \
        if (end == value || *end != '\0') return false;                                      \
        m->f = static_cast<decltype(m->f)>(v);                                               \
        return true;                                                                         \
    }
#define RUNNER_SET_BYTES(f, N)                                                               \
    if (strcmp(key, #f) == 0) {                                                              \
        size_t n = 0;                                                                        \
        return parse_hex(value, m->f, N, &n) && n == N;                                      \
    }
#define RUNNER_PRINT_INT(f) printf(" %s=%lld", #f, static_cast<long long>(m.f));
#define RUNNER_PRINT_BYTES(f, N)                                                             \
    printf(" %s=", #f);                                                                      \
    print_hex(m.f, N);

#define RUNNER_FIELD_FUNCS(NAME, Type, name)                                                 \
    bool set_field(daftc::Type* m, const char* key, const char* value) {                     \
        DAFTC_FIELDS_##NAME(RUNNER_SET_INT, RUNNER_SET_BYTES)                                \
        return false;                                                                        \
    }                                                                                        \
    void print_fields(const daftc::Type& m) {                                                \
        fputs("FIELDS", stdout);                                                             \
        DAFTC_FIELDS_##NAME(RUNNER_PRINT_INT, RUNNER_PRINT_BYTES)                            \
        fputs("\n", stdout);                                                                 \
    }
DAFTC_MESSAGES(RUNNER_FIELD_FUNCS)

// Reads "key=value" tokens from strtok into m.
template <typename T>
void read_fields(T* m) {
    for (char* tok = strtok(nullptr, " "); tok != nullptr; tok = strtok(nullptr, " ")) {
        char* eq = strchr(tok, '=');
        if (eq == nullptr) fail("field token without '='");
        *eq = '\0';
        if (!set_field(m, tok, eq + 1)) fail("unknown field or bad value");
    }
}

// ---- commands -------------------------------------------------------------------------------

#define RUNNER_SENC(NAME, Type, name)                                                        \
    if (strcmp(msg, #NAME) == 0) {                                                           \
        daftc::Type m = daftc::Type();                                                       \
        read_fields(&m);                                                                     \
        uint8_t payload[daftc::MAX_PAYLOAD];                                                 \
        uint8_t frame[daftc::MAX_ENCODED_FRAME];                                             \
        size_t np = 0, nf = 0;                                                               \
        daftc::Status st = daftc::name##_encode(m, payload, sizeof payload, &np);            \
        if (st == daftc::STATUS_OK) st = daftc::name##_frame_encode(m, frame, sizeof frame, &nf); \
        printf("ENC %s ", status_name(st));                                                  \
        print_hex(payload, np);                                                              \
        fputs(" ", stdout);                                                                  \
        print_hex(frame, nf);                                                                \
        fputs("\n", stdout);                                                                 \
        return;                                                                              \
    }

void cmd_senc(const char* msg) {
    DAFTC_MESSAGES(RUNNER_SENC)
    fail("SENC: unknown message");
}

#define RUNNER_SDEC(NAME, Type, name)                                                        \
    case daftc::MSG_##NAME: {                                                                \
        daftc::Type m = daftc::Type();                                                       \
        const daftc::Status st = daftc::name##_decode(payload, len, &m);                     \
        printf("DEC %s\n", status_name(st));                                                 \
        if (st != daftc::STATUS_OK) return;                                                  \
        print_fields(m);                                                                     \
        uint8_t re[daftc::MAX_PAYLOAD];                                                      \
        uint8_t frame[daftc::MAX_ENCODED_FRAME];                                             \
        size_t np = 0, nf = 0;                                                               \
        const daftc::Status st1 = daftc::name##_encode(m, re, sizeof re, &np);               \
        const daftc::Status st2 = daftc::name##_frame_encode(m, frame, sizeof frame, &nf);   \
        if (st1 != daftc::STATUS_OK || st2 != daftc::STATUS_OK) fail("re-encode failed");    \
        fputs("REENC ", stdout);                                                             \
        print_hex(re, np);                                                                   \
        fputs(" ", stdout);                                                                  \
        print_hex(frame, nf);                                                                \
        fputs("\n", stdout);                                                                 \
        return;                                                                              \
    }

void decode_payload(uint8_t msg_id, const uint8_t* payload, size_t len) {
    switch (msg_id) {
        DAFTC_MESSAGES(RUNNER_SDEC)
    default: break;
    }
    fail("frame decoder returned an unknown message id");
}

void cmd_sdec(const char* hex) {
    static uint8_t stream[MAX_BYTES];
    size_t n = 0;
    if (!parse_hex(hex, stream, sizeof stream, &n)) fail("SDEC: bad hex");
    daftc::FrameDecoder d;
    daftc::frame_decoder_init(&d);
    for (size_t i = 0; i < n; ++i) {
        uint8_t id = 0;
        const uint8_t* payload = nullptr;
        size_t len = 0;
        const daftc::Status st = daftc::frame_decoder_push(&d, stream[i], &id, &payload, &len);
        if (st == daftc::STATUS_NEED_MORE) continue;
        printf("PUSH %s\n", status_name(st));
        if (st != daftc::STATUS_OK) continue;
        printf("MSG %u ", static_cast<unsigned>(id));
        print_hex(payload, len);
        fputs("\n", stdout);
        decode_payload(id, payload, len);
    }
    const daftc::DecoderCounters& c = d.counters;
    printf("COUNTERS frames=%u cobs=%u oversize=%u crc=%u truncated=%u version=%u unknown_id=%u bad_length=%u\n",
           c.frames, c.cobs, c.oversize, c.crc, c.truncated, c.version, c.unknown_id, c.bad_length);
}

#define RUNNER_RENC(NAME, Type, name)                                                        \
    if (strcmp(msg, #NAME) == 0) {                                                           \
        daftc::Type m = daftc::Type();                                                       \
        read_fields(&m);                                                                     \
        uint8_t body[daftc::RADIO_MAX_BODY];                                                 \
        size_t nb = 0;                                                                       \
        const daftc::Status st = daftc::name##_radio_encode(m, body, sizeof body, &nb);      \
        printf("ENC %s ", status_name(st));                                                  \
        print_hex(body, nb);                                                                 \
        fputs("\n", stdout);                                                                 \
        return;                                                                              \
    }

void cmd_renc(const char* msg) {
    DAFTC_RADIO_MESSAGES(RUNNER_RENC)
    fail("RENC: unknown radio message");
}

// Presets the robot field, for the messages that have one.
#define RUNNER_PRESET_ROBOT_INT(f) preset(&m.f, #f, robot);
#define RUNNER_PRESET_ROBOT_BYTES(f, N)

template <typename T>
void preset(T* field, const char* name, long robot) {
    if (strcmp(name, "robot") == 0) *field = static_cast<T>(robot);
}

#define RUNNER_RDEC(NAME, Type, name)                                                        \
    case daftc::MSG_##NAME: {                                                                \
        daftc::Type m = daftc::Type();                                                       \
        DAFTC_FIELDS_##NAME(RUNNER_PRESET_ROBOT_INT, RUNNER_PRESET_ROBOT_BYTES)              \
        const daftc::Status st = daftc::name##_radio_decode(body, n, &m);                    \
        printf("DEC %s\n", status_name(st));                                                 \
        if (st != daftc::STATUS_OK) return;                                                  \
        print_fields(m);                                                                     \
        uint8_t re[daftc::RADIO_MAX_BODY];                                                   \
        size_t nb = 0;                                                                       \
        if (daftc::name##_radio_encode(m, re, sizeof re, &nb) != daftc::STATUS_OK) fail("re-encode failed"); \
        fputs("REENC ", stdout);                                                             \
        print_hex(re, nb);                                                                   \
        fputs("\n", stdout);                                                                 \
        return;                                                                              \
    }

void cmd_rdec(const char* hex, const char* robot_text) {
    uint8_t body[daftc::RADIO_MAX_PAYLOAD * 4];
    size_t n = 0;
    if (!parse_hex(hex, body, sizeof body, &n)) fail("RDEC: bad hex");
    const long robot = strtol(robot_text, nullptr, 10);
    uint8_t id = 0;
    const daftc::Status st = daftc::radio_body_check(body, n, &id);
    printf("CHECK %s\n", status_name(st));
    if (st != daftc::STATUS_OK) return;
    switch (id) {
        DAFTC_RADIO_MESSAGES(RUNNER_RDEC)
    default: break;
    }
    fail("radio_body_check accepted an id no radio decoder knows");
}

}  // namespace

int main() {
    static char line[2 * MAX_BYTES + 256];
    while (fgets(line, sizeof line, stdin) != nullptr) {
        const size_t len = strlen(line);
        if (len > 0 && line[len - 1] != '\n' && !feof(stdin)) fail("line too long");
        line[strcspn(line, "\r\n")] = '\0';
        char* cmd = strtok(line, " ");
        if (cmd == nullptr) continue;
        if (strcmp(cmd, "SENC") == 0 || strcmp(cmd, "RENC") == 0) {
            const char* msg = strtok(nullptr, " ");
            if (msg == nullptr) fail("missing message name");
            if (cmd[0] == 'S') {
                cmd_senc(msg);
            } else {
                cmd_renc(msg);
            }
        } else if (strcmp(cmd, "CONST") == 0) {
            const uint8_t check[] = {'1', '2', '3', '4', '5', '6', '7', '8', '9'};
            printf("CONST protocol_version=%u schema_hash=%lu max_payload=%u max_raw_frame=%u "
                   "max_encoded_frame=%u radio_max_payload=%u radio_max_body=%u radio_auth_trailer=%u "
                   "crc_check=%u\n",
                   static_cast<unsigned>(daftc::PROTOCOL_VERSION), static_cast<unsigned long>(daftc::SCHEMA_HASH),
                   static_cast<unsigned>(daftc::MAX_PAYLOAD), static_cast<unsigned>(daftc::MAX_RAW_FRAME),
                   static_cast<unsigned>(daftc::MAX_ENCODED_FRAME), static_cast<unsigned>(daftc::RADIO_MAX_PAYLOAD),
                   static_cast<unsigned>(daftc::RADIO_MAX_BODY), static_cast<unsigned>(daftc::RADIO_AUTH_TRAILER),
                   static_cast<unsigned>(daftc::crc16(check, sizeof check)));
        } else if (strcmp(cmd, "SDEC") == 0) {
            const char* hex = strtok(nullptr, " ");
            cmd_sdec(hex != nullptr ? hex : "-");
        } else if (strcmp(cmd, "RDEC") == 0) {
            const char* hex = strtok(nullptr, " ");
            const char* robot = strtok(nullptr, " ");
            if (hex == nullptr || robot == nullptr) fail("RDEC needs <body_hex> <robot>");
            cmd_rdec(hex, robot);
        } else {
            fail("unknown command");
        }
        fputs("END\n", stdout);
        fflush(stdout);
    }
    return 0;
}
