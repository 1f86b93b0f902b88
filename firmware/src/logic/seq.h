// seq.h: the protocol's "newer sequence number" rule.
#ifndef DAFTC_FW_SEQ_H
#define DAFTC_FW_SEQ_H

#include <stdint.h>

namespace daftc {
namespace fw {

// COMMAND seq wraps: seq is newer than last when (seq - last) mod 2^16 is in 1..32767.
inline bool seq_newer(uint16_t seq, uint16_t last) {
    const uint16_t d = static_cast<uint16_t>(seq - last);
    return d >= 1u && d <= 32767u;
}

}  // namespace fw
}  // namespace daftc

#endif  // DAFTC_FW_SEQ_H
