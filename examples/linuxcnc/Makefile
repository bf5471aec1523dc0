# Builds the example's HAL realtime modules and installs them into LinuxCNC's module folder
# (halrun loads modules only from there; `loadrt /full/path` is refused).
#
#   make f64bits   the exact-logging helper (plain halcompile, no extra libraries)
#   make refgov    the governor: refgov.comp preprocessed to C by halcompile, linked with
#                  refgov's static C library (halcompile --compile drops extra link arguments
#                  for realtime modules, so the module is built with LinuxCNC's Makefile.modinc)
#
# REFGOV_LIB: the static library (cargo build --release -p refgov-capi), REFGOV_INCLUDE: refgov.h.

ROOT := $(abspath $(dir $(lastword $(MAKEFILE_LIST)))/../..)
REFGOV_LIB ?= $(ROOT)/target/release/librefgov_capi.a
REFGOV_INCLUDE ?= $(ROOT)/crates/refgov-capi/include
BUILD ?= $(ROOT)/target/linuxcnc
MODULES := $(shell pkg-config --variable=libdir linuxcnc 2>/dev/null || echo /usr/lib)/linuxcnc/modules
MODINC := $(shell halcompile --print-modinc)
HERE := $(abspath $(dir $(lastword $(MAKEFILE_LIST))))

.PHONY: all f64bits refgov clean

all: f64bits refgov

f64bits: $(MODULES)/f64bits.so

$(MODULES)/f64bits.so: $(HERE)/f64bits.comp
	halcompile --install $< > /dev/null

refgov: $(MODULES)/refgov.so

$(MODULES)/refgov.so: $(HERE)/refgov.comp $(HERE)/module.mk $(REFGOV_LIB) $(REFGOV_INCLUDE)/refgov.h
	mkdir -p $(BUILD)
	halcompile --preprocess -o $(BUILD)/refgov.c $(HERE)/refgov.comp > /dev/null
	mv $(BUILD)/refgov.c $(BUILD)/refgov_impl.c
	cp $(HERE)/module.mk $(BUILD)/Makefile
	$(MAKE) -s -C $(BUILD) modules MODINC=$(MODINC) REFGOV_LIB=$(REFGOV_LIB) \
		REFGOV_INCLUDE=$(REFGOV_INCLUDE)
	cp $(BUILD)/refgov.so $(MODULES)/refgov.so

clean:
	rm -rf $(BUILD)
