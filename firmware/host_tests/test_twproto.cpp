// Host unit tests of the protocol core against firmware/test_vectors.json.
// Usage: test_twproto PATH/TO/test_vectors.json   (exit status 0 = all passed)
#include <cstdio>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "../touchwild_pad/twproto.h"
#include "mini_json.h"

static int failures = 0;

#define CHECK(cond, ...)                                          \
    do {                                                          \
        if (!(cond)) {                                            \
            ++failures;                                           \
            std::printf("FAIL %s:%d: ", __FILE__, __LINE__);      \
            std::printf(__VA_ARGS__);                             \
            std::printf("\n");                                    \
        }                                                         \
    } while (0)

static std::vector<uint8_t> from_hex(const std::string& hex) {
    std::vector<uint8_t> out;
    for (size_t i = 0; i + 1 < hex.size(); i += 2) out.push_back((uint8_t)std::stoi(hex.substr(i, 2), nullptr, 16));
    return out;
}

static std::string to_hex(const uint8_t* data, size_t len) {
    static const char* digits = "0123456789abcdef";
    std::string out;
    for (size_t i = 0; i < len; ++i) { out += digits[data[i] >> 4]; out += digits[data[i] & 15]; }
    return out;
}

static void test_closed_form() {
    const char* check = "123456789";  // the CRC catalogue's check string
    CHECK(twproto::crc16((const uint8_t*)check, 9) == 0x29B1, "CRC-16/CCITT-FALSE check value");
    CHECK(twproto::FRAME_LEN == 496 && twproto::PAYLOAD_LEN == 480, "frame sizes");
    uint8_t payload[twproto::PAYLOAD_LEN] = {0};
    twproto::set_value(payload, 0, 1023);  // bits 0..9 set: ff 03
    twproto::set_value(payload, 1, 1);     // bit 10: 0x04 in byte 1
    CHECK(payload[0] == 0xFF && payload[1] == 0x07 && payload[2] == 0x00, "packing of the first two values");
    twproto::set_value(payload, 383, 1023);  // the last value fills the top 10 bits of the last two bytes
    CHECK(payload[478] == 0xC0 && payload[479] == 0xFF, "packing of the last value");
    for (uint16_t i = 0; i < twproto::N_VALUES; ++i) twproto::set_value(payload, i, (uint16_t)(i * 37 % 1024));
    bool same = true;
    for (uint16_t i = 0; i < twproto::N_VALUES; ++i) same &= twproto::get_value(payload, i) == i * 37 % 1024;
    CHECK(same, "set_value/get_value round trip");
}

static void test_frames(const mini_json::Value& doc) {
    CHECK(doc["frame_len"].number == twproto::FRAME_LEN, "frame_len in the vectors");
    CHECK(doc["protocol_version"].number == twproto::VERSION, "protocol version in the vectors");
    for (const auto& c : doc["frames"].items) {
        const std::string& name = c["name"].text;
        uint16_t values[twproto::N_VALUES];
        for (size_t i = 0; i < twproto::N_VALUES; ++i) values[i] = (uint16_t)c["values"].items.at(i).number;
        uint8_t frame[twproto::FRAME_LEN];
        twproto::encode_frame(frame, (uint8_t)c["pad_id"].number, (uint32_t)c["seq"].number,
                              (uint32_t)c["device_time_us"].number, values);
        CHECK(to_hex(frame, sizeof frame) == c["hex"].text, "%s: encoded bytes differ", name.c_str());
        std::vector<uint8_t> raw = from_hex(c["hex"].text);
        static twproto::Frame out;
        CHECK(twproto::decode_frame(raw.data(), raw.size(), &out) == twproto::DECODE_OK, "%s: decode", name.c_str());
        CHECK(out.seq == (uint32_t)c["seq"].number && out.pad_id == c["pad_id"].number &&
                  out.device_time_us == (uint32_t)c["device_time_us"].number,
              "%s: decoded header", name.c_str());
        bool same = true;
        for (size_t i = 0; i < twproto::N_VALUES; ++i) same &= out.values[i] == values[i];
        CHECK(same, "%s: decoded values", name.c_str());
        CHECK(twproto::get_u16(frame + twproto::FRAME_LEN - 2) == c["crc"].number, "%s: crc field", name.c_str());
    }
}

static void test_bad_frames(const mini_json::Value& doc) {
    for (const auto& c : doc["bad_frames"].items) {
        std::vector<uint8_t> raw = from_hex(c["hex"].text);
        static twproto::Frame out;
        twproto::DecodeStatus got = twproto::decode_frame(raw.data(), raw.size(), &out);
        const std::string& expect = c["expect"].text;
        twproto::DecodeStatus want = expect == "crc" ? twproto::DECODE_BAD_CRC
                                     : expect == "version" ? twproto::DECODE_BAD_VERSION
                                                           : twproto::DECODE_BAD_LENGTH;
        CHECK(got == want, "%s: status %d, expected %s", c["name"].text.c_str(), (int)got, expect.c_str());
    }
}

int main(int argc, char** argv) {
    if (argc != 2) {
        std::fprintf(stderr, "usage: %s firmware/test_vectors.json\n", argv[0]);
        return 2;
    }
    std::ifstream in(argv[1]);
    if (!in) {
        std::fprintf(stderr, "cannot read %s: run from the repository root or pass the path\n", argv[1]);
        return 2;
    }
    std::stringstream text;
    text << in.rdbuf();
    mini_json::Value doc = mini_json::Parser(text.str()).parse();
    test_closed_form();
    test_frames(doc);
    test_bad_frames(doc);
    std::printf("%s: %zu frame vectors, %zu bad-frame vectors, %d failure(s)\n", failures ? "FAILED" : "ok",
                doc["frames"].items.size(), doc["bad_frames"].items.size(), failures);
    return failures ? 1 : 0;
}
