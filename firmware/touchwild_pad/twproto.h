// touchwild pad protocol core: frame layout, 10-bit packing, CRC-16/CCITT-FALSE.
//
// Plain C++ (no Arduino, no standard library beyond <stdint.h>/<stddef.h>) so the same
// header builds for the ATmega32U4 sketch and for the host unit tests. See ../PROTOCOL.md.
#ifndef TOUCHWILD_TWPROTO_H
#define TOUCHWILD_TWPROTO_H

#include <stddef.h>
#include <stdint.h>

namespace twproto {

const uint8_t SYNC0 = 0xA5;
const uint8_t SYNC1 = 0x5A;
const uint8_t VERSION = 1;
const uint8_t ROWS = 12;
const uint8_t COLS = 32;
const uint16_t N_VALUES = ROWS * COLS;             // 384 taxels, row-major
const uint16_t VALUE_MAX = 1023;                   // 10-bit ADC
const uint16_t PAYLOAD_LEN = N_VALUES * 10 / 8;    // 480 bytes of packed values
const uint16_t MAX_PAYLOAD_LEN = 1024;             // larger length fields are false syncs

// Byte offsets inside a frame (all multi-byte fields little-endian).
const uint16_t OFF_VERSION = 2;
const uint16_t OFF_PAD_ID = 3;
const uint16_t OFF_LEN = 4;
const uint16_t OFF_SEQ = 6;
const uint16_t OFF_TIME = 10;
const uint16_t HEADER_LEN = 14;
const uint16_t CRC_LEN = 2;
const uint16_t FRAME_LEN = HEADER_LEN + PAYLOAD_LEN + CRC_LEN;  // 496 bytes

// CRC-16/CCITT-FALSE: poly 0x1021, init 0xFFFF, no reflection, no final xor.
inline uint16_t crc16_update(uint16_t crc, uint8_t byte) {
    crc ^= (uint16_t)byte << 8;
    for (uint8_t bit = 0; bit < 8; ++bit) {
        crc = (crc & 0x8000) ? (uint16_t)((crc << 1) ^ 0x1021) : (uint16_t)(crc << 1);
    }
    return crc;
}

inline uint16_t crc16(const uint8_t* data, size_t len) {
    uint16_t crc = 0xFFFF;
    for (size_t i = 0; i < len; ++i) crc = crc16_update(crc, data[i]);
    return crc;
}

inline void put_u16(uint8_t* p, uint16_t v) {
    p[0] = (uint8_t)v;
    p[1] = (uint8_t)(v >> 8);
}

inline void put_u32(uint8_t* p, uint32_t v) {
    for (uint8_t i = 0; i < 4; ++i) p[i] = (uint8_t)(v >> (8 * i));
}

inline uint16_t get_u16(const uint8_t* p) { return (uint16_t)(p[0] | ((uint16_t)p[1] << 8)); }

inline uint32_t get_u32(const uint8_t* p) {
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
}

// Value i occupies bits [10*i, 10*i+10) of the payload read as a little-endian bit stream
// (stream bit k is bit k%8 of byte k/8). The bit shift is 0, 2, 4 or 6, so one value
// always lies within a 16-bit window of two consecutive bytes.
inline void set_value(uint8_t* payload, uint16_t index, uint16_t value) {
    uint16_t bit = index * 10;
    uint16_t byte = bit >> 3;
    uint8_t shift = bit & 7;
    uint16_t mask = (uint16_t)(0x3FFu << shift);  // unsigned: 16-bit int on AVR
    uint16_t window = get_u16(payload + byte);
    window = (uint16_t)((window & ~mask) | (((value & 0x3FFu) << shift) & mask));
    put_u16(payload + byte, window);
}

inline uint16_t get_value(const uint8_t* payload, uint16_t index) {
    uint16_t bit = index * 10;
    return (uint16_t)((get_u16(payload + (bit >> 3)) >> (bit & 7)) & 0x3FFu);
}

// Writes sync, header and CRC around a payload already filled with set_value().
inline void finalize_frame(uint8_t* frame, uint8_t pad_id, uint32_t seq, uint32_t device_time_us) {
    frame[0] = SYNC0;
    frame[1] = SYNC1;
    frame[OFF_VERSION] = VERSION;
    frame[OFF_PAD_ID] = pad_id;
    put_u16(frame + OFF_LEN, PAYLOAD_LEN);
    put_u32(frame + OFF_SEQ, seq);
    put_u32(frame + OFF_TIME, device_time_us);
    uint16_t crc = crc16(frame + OFF_VERSION, HEADER_LEN - OFF_VERSION + PAYLOAD_LEN);
    put_u16(frame + HEADER_LEN + PAYLOAD_LEN, crc);
}

// Encodes a whole frame from row-major values (N_VALUES entries) into frame[FRAME_LEN].
inline void encode_frame(uint8_t* frame, uint8_t pad_id, uint32_t seq, uint32_t device_time_us,
                         const uint16_t* values) {
    uint8_t* payload = frame + HEADER_LEN;
    for (uint16_t i = 0; i < PAYLOAD_LEN; ++i) payload[i] = 0;
    for (uint16_t i = 0; i < N_VALUES; ++i) set_value(payload, i, values[i]);
    finalize_frame(frame, pad_id, seq, device_time_us);
}

enum DecodeStatus { DECODE_OK = 0, DECODE_BAD_SYNC, DECODE_BAD_LENGTH, DECODE_BAD_CRC, DECODE_BAD_VERSION };

struct Frame {
    uint8_t version;
    uint8_t pad_id;
    uint32_t seq;
    uint32_t device_time_us;
    uint16_t values[N_VALUES];
};

// Checks one complete frame in the order a stream decoder must: sync, length bound, CRC
// (over the length the header states), then version/layout. Fills out on DECODE_OK.
inline DecodeStatus decode_frame(const uint8_t* data, size_t len, Frame* out) {
    if (len < HEADER_LEN + CRC_LEN || data[0] != SYNC0 || data[1] != SYNC1) return DECODE_BAD_SYNC;
    uint16_t payload_len = get_u16(data + OFF_LEN);
    if (payload_len > MAX_PAYLOAD_LEN || len != (size_t)HEADER_LEN + payload_len + CRC_LEN) {
        return DECODE_BAD_LENGTH;
    }
    uint16_t crc = crc16(data + OFF_VERSION, HEADER_LEN - OFF_VERSION + payload_len);
    if (crc != get_u16(data + HEADER_LEN + payload_len)) return DECODE_BAD_CRC;
    if (data[OFF_VERSION] != VERSION || payload_len != PAYLOAD_LEN) return DECODE_BAD_VERSION;
    out->version = data[OFF_VERSION];
    out->pad_id = data[OFF_PAD_ID];
    out->seq = get_u32(data + OFF_SEQ);
    out->device_time_us = get_u32(data + OFF_TIME);
    for (uint16_t i = 0; i < N_VALUES; ++i) out->values[i] = get_value(data + HEADER_LEN, i);
    return DECODE_OK;
}

}  // namespace twproto

#endif  // TOUCHWILD_TWPROTO_H
