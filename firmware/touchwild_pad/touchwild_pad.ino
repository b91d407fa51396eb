// touchwild tactile pad firmware (ATmega32U4, Arduino Leonardo class boards).
//
// Scans a 12x32 piezoresistive matrix: a walking one through four daisy-chained 74HC595
// shift registers drives one column at a time, a 16-channel analog multiplexer
// (CD74HC4067) selects the row read by the 10-bit ADC. Each frame carries the pad id, a
// sequence number and the microcontroller clock (micros() at the middle of the scan), in
// the binary frame of ../PROTOCOL.md (sync word, version, length, CRC-16/CCITT-FALSE).
// The values are packed straight into the frame buffer, so RAM holds one 496-byte frame.
#include "twproto.h"

#ifndef TW_PAD_ID
#define TW_PAD_ID 0  // 0 = left finger, 1 = right finger; set with `make PAD_ID=1`
#endif
#ifndef TW_FRAME_RATE_HZ
#define TW_FRAME_RATE_HZ 23
#endif

const uint32_t SERIAL_BAUD = 2000000;  // nominal: the 32U4's USB CDC ignores it (never 1200: bootloader)
const uint32_t FRAME_PERIOD_US = 1000000UL / TW_FRAME_RATE_HZ;
const uint8_t MUX_SELECT_PINS[4] = {4, 5, 6, 7};  // S0..S3
const uint8_t MUX_SIGNAL_PIN = A0;
const uint8_t FIRST_MUX_CHANNEL = 4;  // the pad's 12 rows sit on mux channels 4..15
const uint8_t SR_DATA_PIN = 8;
const uint8_t SR_CLOCK_PIN = 9;
const uint8_t SR_LATCH_PIN = 10;
const uint8_t SETTLE_US = 4;  // after a mux switch, before the conversion

static uint8_t frame[twproto::FRAME_LEN];
static uint32_t seq = 0;
static uint32_t next_frame_us = 0;

static void shift_column_bit(bool driven) {
    digitalWrite(SR_DATA_PIN, driven ? HIGH : LOW);
    digitalWrite(SR_CLOCK_PIN, HIGH);
    digitalWrite(SR_CLOCK_PIN, LOW);
    digitalWrite(SR_LATCH_PIN, HIGH);
    digitalWrite(SR_LATCH_PIN, LOW);
}

static void select_row(uint8_t row) {
    uint8_t channel = FIRST_MUX_CHANNEL + row;
    for (uint8_t i = 0; i < 4; ++i) digitalWrite(MUX_SELECT_PINS[i], (channel >> i) & 1 ? HIGH : LOW);
}

// One full scan into the frame payload; returns micros() at the middle of the scan.
static uint32_t scan_matrix() {
    uint8_t* payload = frame + twproto::HEADER_LEN;
    uint32_t start_us = micros();
    for (uint8_t col = 0; col < twproto::COLS; ++col) {
        shift_column_bit(col == 0);  // a single one walks along the 32 outputs
        for (uint8_t row = 0; row < twproto::ROWS; ++row) {
            select_row(row);
            delayMicroseconds(SETTLE_US);
            twproto::set_value(payload, row * twproto::COLS + col, (uint16_t)analogRead(MUX_SIGNAL_PIN));
        }
    }
    shift_column_bit(false);  // release the last column between frames
    uint32_t end_us = micros();
    return start_us + (end_us - start_us) / 2;
}

void setup() {
    for (uint8_t i = 0; i < 4; ++i) pinMode(MUX_SELECT_PINS[i], OUTPUT);
    pinMode(SR_DATA_PIN, OUTPUT);
    pinMode(SR_CLOCK_PIN, OUTPUT);
    pinMode(SR_LATCH_PIN, OUTPUT);
    ADCSRA = (ADCSRA & 0xF8) | 0x04;  // ADC prescaler 16: 1 MHz ADC clock, ~16 us a conversion
    for (uint8_t i = 0; i < twproto::COLS; ++i) shift_column_bit(false);
    Serial.begin(SERIAL_BAUD);
    next_frame_us = micros();
}

void loop() {
    if ((int32_t)(micros() - next_frame_us) < 0) return;
    next_frame_us += FRAME_PERIOD_US;
    if ((int32_t)(micros() - next_frame_us) > 0) next_frame_us = micros() + FRAME_PERIOD_US;  // fell behind
    uint32_t t_us = scan_matrix();
    twproto::finalize_frame(frame, TW_PAD_ID, seq++, t_us);
    // Only while the host holds the port open (DTR): a closed port must not stall the scan.
    // Frames made meanwhile still take a sequence number, so the host counts them as drops.
    if (Serial) Serial.write(frame, twproto::FRAME_LEN);
}
