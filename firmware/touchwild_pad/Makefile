# AVR build of the pad sketch with Debian's arduino-mk (gcc-avr, avr-libc, arduino-core-avr).
#   make            build for pad 0 (left);  make PAD_ID=1  for the right pad
#   make upload     flash a board on MONITOR_PORT (see ../../docs/capture.md)
PAD_ID ?= 0
ARDUINO_DIR ?= /usr/share/arduino
BOARD_TAG = leonardo
ARDUINO_LIBS =
OBJDIR = ../build-$(BOARD_TAG)-pad$(PAD_ID)
CXXFLAGS_STD = -std=gnu++1z -fno-threadsafe-statics
CPPFLAGS += -DDECIMAL_DIG=9 -DTW_PAD_ID=$(PAD_ID)
MONITOR_PORT ?= /dev/touchwild-pad-left
include /usr/share/arduino/Arduino.mk
