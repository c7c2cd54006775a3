# Builds the UNO sketch with Debian's avr-g++ (gcc-avr, avr-libc) and the Arduino AVR core
# (arduino-core-avr), without the Arduino IDE: `make -C firmware/uno` -> build/uno/uno.hex.
# The sketch is C++ over the portable core in ../lib; the link is checked to hold no heap.
ARDUINO_DIR ?= /usr/share/arduino
BUILD       ?= ../../build/uno
CORE        := $(ARDUINO_DIR)/hardware/arduino/avr/cores/arduino
VARIANT     := $(ARDUINO_DIR)/hardware/arduino/avr/variants/standard
LIB         := ../lib/src
MCU         := atmega328p
CC          := avr-gcc
CXX         := avr-g++

FLAGS    := -mmcu=$(MCU) -DF_CPU=16000000L -DARDUINO=10819 -DARDUINO_AVR_UNO -DARDUINO_ARCH_AVR \
            -Os -g -ffunction-sections -fdata-sections -I$(CORE) -I$(VARIANT) -I$(LIB)
CFLAGS   := $(FLAGS) -std=gnu11
CXXFLAGS := $(FLAGS) -std=gnu++11 -fno-exceptions -fno-threadsafe-statics -fno-rtti
WARN     := -Wall -Wextra -Werror

# WString (heap-based String) is left out: the sketch never uses it, and Debian's copy needs
# C11 float.h macros that avr-g++ 5.4 does not define in C++.
CORE_SRC := $(filter-out $(CORE)/WString.cpp,$(wildcard $(CORE)/*.c $(CORE)/*.cpp $(CORE)/*.S))
CORE_OBJ := $(patsubst $(CORE)/%,$(BUILD)/core/%.o,$(CORE_SRC))
LIB_SRC  := $(wildcard $(LIB)/*.cpp)
LIB_OBJ  := $(patsubst $(LIB)/%,$(BUILD)/lib/%.o,$(LIB_SRC))

.PHONY: all clean
all: $(BUILD)/uno.hex
	@avr-size -C --mcu=$(MCU) $(BUILD)/uno.elf | grep -E "Program|Data"
	@if avr-nm $(BUILD)/uno.elf | grep -qE " (malloc|free|_Znwj|_Znaj)$$"; then \
	  echo "error: the UNO image uses the heap"; exit 1; fi
	@echo "UNO firmware: $(BUILD)/uno.hex (no heap)"

$(BUILD)/core/%.c.o: $(CORE)/%.c
	@mkdir -p $(dir $@)
	$(CC) $(CFLAGS) -c $< -o $@
$(BUILD)/core/%.cpp.o: $(CORE)/%.cpp
	@mkdir -p $(dir $@)
	$(CXX) $(CXXFLAGS) -c $< -o $@
$(BUILD)/core/%.S.o: $(CORE)/%.S
	@mkdir -p $(dir $@)
	$(CC) $(FLAGS) -x assembler-with-cpp -c $< -o $@
$(BUILD)/lib/%.cpp.o: $(LIB)/%.cpp
	@mkdir -p $(dir $@)
	$(CXX) $(CXXFLAGS) $(WARN) -c $< -o $@

# The IDE's .ino step: Arduino.h first; every function is declared before use, so no
# prototypes need generating.
$(BUILD)/uno.ino.cpp: uno.ino
	@mkdir -p $(dir $@)
	{ echo '#include <Arduino.h>'; echo '#line 1 "uno.ino"'; cat $<; } > $@
$(BUILD)/uno.ino.o: $(BUILD)/uno.ino.cpp
	$(CXX) $(CXXFLAGS) $(WARN) -I. -c $< -o $@

$(BUILD)/core.a: $(CORE_OBJ)
	avr-gcc-ar rcs $@ $^
$(BUILD)/uno.elf: $(BUILD)/uno.ino.o $(LIB_OBJ) $(BUILD)/core.a
	$(CC) -mmcu=$(MCU) -Os -Wl,--gc-sections -o $@ $(BUILD)/uno.ino.o $(LIB_OBJ) $(BUILD)/core.a -lm
$(BUILD)/uno.hex: $(BUILD)/uno.elf
	avr-objcopy -O ihex -R .eeprom $< $@

clean:
	rm -rf $(BUILD)
