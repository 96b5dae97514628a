# Build and flash the ARQ Hall firmware with Debian's arduino-mk (apt install arduino-mk avrdude).
#   make                              build build-nano-atmega328/arduino_hall.hex
#   make upload PORT=/dev/ttyUSB0     flash over the Nano's bootloader (115200 baud)
#   make upload PORT=/dev/ttyUSB0 OLD_BOOTLOADER=1    Nanos with the old bootloader (57600 baud; arduino-cli's
#                                     -b arduino:avr:nano:cpu=atmega328old, the IDE's "ATmega328P (Old Bootloader)")
#   make OBJDIR=/tmp/x                build elsewhere (the tests do this)
# The folder is also a standard sketch: the Arduino IDE and arduino-cli build arduino_hall.ino unchanged.

BOARD_TAG      = nano
BOARD_SUB      = atmega328
ifeq ($(OLD_BOOTLOADER),1)
  BOARD_SUB    = atmega328old
endif
ARDUINO_DIR   ?= /usr/share/arduino
AVR_TOOLS_DIR ?= /usr
AVRDUDE_CONF  ?= /etc/avrdude.conf
TARGET         = arduino_hall
# Each board variant in its own object directory: arduino-mk does not rebuild when only flags change.
OBJDIR        ?= $(CURDIR)/build-$(BOARD_TAG)-$(BOARD_SUB)
MONITOR_PORT  ?= $(PORT)
MONITOR_BAUDRATE = 1000000
ARDUINO_LIBS   =
# Debian's gcc-avr 5.4 lacks DECIMAL_DIG, which the core's WString.cpp uses.
CXXFLAGS      += -DDECIMAL_DIG=__DECIMAL_DIG__
CFLAGS_STD     = -std=gnu11
CXXFLAGS_STD   = -std=gnu++11

include $(ARDUINO_DIR)/Arduino.mk
