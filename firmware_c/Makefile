# C99 reference of the autopilot core. Targets (all write under build/):
#   make / make all   static + shared libraries, double and float
#   make static       build/libauvcore_double.a, build/libauvcore_float.a
#   make shared       build/libauvcore_double.so, build/libauvcore_float.so (ctypes binding)
#   make test         cmocka unit tests + committed step vectors, double and float builds
#   make sanitize     the same tests built with -fsanitize=address,undefined
#   make bench        build/bench_double, build/bench_float (host timing / callgrind)
#   make m4-report    Cortex-M4F float object: arm-none-eabi-size and -fstack-usage figures
#   make m4-nodouble  the Cortex-M4F servo codec / units objects call no soft-double (__aeabi_d*)
#   make fuzz         libFuzzer target (clang) run for FUZZ_SECONDS (default 20)
#   make gen-check    the generated headers are up to date with params.toml / shared.toml
#   make clean
# Targets whose tool is missing print why and exit 0 (SKIP), they never fail silently.

CC      ?= cc
ifeq ($(origin CC),default)
CC := gcc
endif
PYTHON  ?= $(shell [ -x ../.venv/bin/python ] && echo ../.venv/bin/python || echo python3)
ARM_CC  ?= arm-none-eabi-gcc
ARM_SIZE ?= arm-none-eabi-size
ARM_NM  ?= arm-none-eabi-nm
CLANG   ?= clang
FUZZ_SECONDS ?= 20

B := build
SRCS := src/auv_params.c src/auv_vehicle.c src/auv_guidance.c src/auv_fuzzy.c src/auv_core.c \
        src/auv_seabed.c src/auv_path3d.c src/auv_core3d.c \
        src/servo_codec.c src/servo_units.c src/auv_abi.c
# The DroneCAN codec (integers only) and its float16 conversion: in the host libraries (.a, .so),
# not in the Cortex-M4F size images (make m4-dronecan builds and checks their objects).
DC_SRCS := src/dronecan_codec.c src/dronecan_f16.c
SRCS += $(DC_SRCS)
HDRS := include/auv_core.h include/auv_params_gen.h include/auv_shared_gen.h src/auv_internal.h src/auv_brake.h \
        include/servo_codec.h include/servo_units.h include/dronecan_codec.h include/dronecan_f16.h
VECTORS := ../tests/vectors

WARN   := -std=c99 -Wall -Wextra -Werror -pedantic -Wconversion -Wdouble-promotion \
          -Wfloat-equal -Wshadow -Wstrict-prototypes -Wmissing-prototypes
# -ffp-contract=off: no fused multiply-add, every operation rounded as in Python.
# sin/cos are not merged into sincos so that the same libm entry points as CPython are used.
FPFLAGS := -ffp-contract=off -fno-builtin-sin -fno-builtin-cos -fno-builtin-sinf \
           -fno-builtin-cosf
# The host builds (libraries, tests, bench) at -O3: the same IEEE operations as -O2 (no
# -ffast-math, -ffp-contract=off above: GCC vectorises no floating-point reduction without
# -fassociative-math), checked bit for bit by make test and tests/c/; the field preset's step
# 7,900 -> 6,700 instructions (callgrind). The Cortex-M4F builds use M4FLAGS (-Os), not this.
CFLAGS ?= -O3
ALLCFLAGS := $(WARN) $(FPFLAGS) $(CFLAGS) -Iinclude -Isrc
LDLIBS := -lm

HAVE_CMOCKA := $(shell { pkg-config --exists cmocka 2>/dev/null || test -f /usr/include/cmocka.h; } && echo yes)
HAVE_ARM := $(shell command -v $(ARM_CC) >/dev/null 2>&1 && echo yes)
HAVE_CLANG := $(shell echo 'int LLVMFuzzerTestOneInput(const char *d, unsigned long n) { (void)d; (void)n; return 0; }' | $(CLANG) -fsanitize=fuzzer -x c - -o /dev/null >/dev/null 2>&1 && echo yes)

.PHONY: all static shared test sanitize test-dronecan sanitize-dronecan bench m4 m4-report \
        m4-nodouble m4-dronecan fuzz gen-check clean pil pil-report pil-bench

all: static shared

# ---- libraries --------------------------------------------------------------------------
$(B)/double/%.o: src/%.c $(HDRS)
	@mkdir -p $(@D)
	$(CC) $(ALLCFLAGS) -c $< -o $@
$(B)/float/%.o: src/%.c $(HDRS)
	@mkdir -p $(@D)
	$(CC) $(ALLCFLAGS) -DAUV_REAL_FLOAT -c $< -o $@

OBJ_D := $(patsubst src/%.c,$(B)/double/%.o,$(SRCS))
OBJ_F := $(patsubst src/%.c,$(B)/float/%.o,$(SRCS))

$(B)/libauvcore_double.a: $(OBJ_D)
	$(AR) rcs $@ $^
$(B)/libauvcore_float.a: $(OBJ_F)
	$(AR) rcs $@ $^

$(B)/libauvcore_double.so: $(SRCS) $(HDRS)
	@mkdir -p $(B)
	$(CC) $(ALLCFLAGS) -fPIC -shared $(SRCS) -o $@ $(LDLIBS)
$(B)/libauvcore_float.so: $(SRCS) $(HDRS)
	@mkdir -p $(B)
	$(CC) $(ALLCFLAGS) -DAUV_REAL_FLOAT -fPIC -shared $(SRCS) -o $@ $(LDLIBS)

static: $(B)/libauvcore_double.a $(B)/libauvcore_float.a
shared: $(B)/libauvcore_double.so $(B)/libauvcore_float.so

# ---- unit tests (cmocka) ----------------------------------------------------------------
TEST_SRCS := tests/test_core.c tests/vectors.c
TEST_HDRS := tests/vectors.h

$(B)/test_double: $(TEST_SRCS) $(TEST_HDRS) $(B)/libauvcore_double.a
	$(CC) $(ALLCFLAGS) -Wno-missing-prototypes $(TEST_SRCS) $(B)/libauvcore_double.a -o $@ -lcmocka $(LDLIBS)
$(B)/test_float: $(TEST_SRCS) $(TEST_HDRS) $(B)/libauvcore_float.a
	$(CC) $(ALLCFLAGS) -Wno-missing-prototypes -DAUV_REAL_FLOAT $(TEST_SRCS) $(B)/libauvcore_float.a -o $@ -lcmocka $(LDLIBS)

# the DroneCAN codec's tests (tests/vectors/dronecan_frames.txt): integers and float, one build
DC_TEST_SRCS := tests/test_dronecan.c
$(B)/test_dronecan: $(DC_TEST_SRCS) $(B)/libauvcore_double.a
	$(CC) $(ALLCFLAGS) -Wno-missing-prototypes $(DC_TEST_SRCS) $(B)/libauvcore_double.a -o $@ -lcmocka $(LDLIBS)

test:
ifeq ($(HAVE_CMOCKA),yes)
	$(MAKE) $(B)/test_double $(B)/test_float $(B)/test_dronecan
	AUV_VECTORS=$(VECTORS) ./$(B)/test_double
	AUV_VECTORS=$(VECTORS) ./$(B)/test_float
	AUV_VECTORS=$(VECTORS) ./$(B)/test_dronecan
else
	@echo "SKIP make test: cmocka not found (apt-get install -y --no-install-recommends libcmocka-dev, or run ./setup.sh)"
endif

SAN := -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer -g -O1
$(B)/test_san_double: $(TEST_SRCS) $(TEST_HDRS) $(SRCS) $(HDRS)
	@mkdir -p $(B)
	$(CC) $(WARN) -Wno-missing-prototypes $(FPFLAGS) $(SAN) -Iinclude -Isrc $(TEST_SRCS) $(SRCS) -o $@ -lcmocka $(LDLIBS)
$(B)/test_san_float: $(TEST_SRCS) $(TEST_HDRS) $(SRCS) $(HDRS)
	@mkdir -p $(B)
	$(CC) $(WARN) -Wno-missing-prototypes $(FPFLAGS) $(SAN) -DAUV_REAL_FLOAT -Iinclude -Isrc $(TEST_SRCS) $(SRCS) -o $@ -lcmocka $(LDLIBS)

$(B)/test_san_dronecan: $(DC_TEST_SRCS) $(DC_SRCS) $(HDRS)
	@mkdir -p $(B)
	$(CC) $(WARN) -Wno-missing-prototypes $(FPFLAGS) $(SAN) -Iinclude -Isrc $(DC_TEST_SRCS) $(DC_SRCS) -o $@ -lcmocka $(LDLIBS)

# the DroneCAN tests alone (tests/c/test_dronecan_c.py)
test-dronecan:
ifeq ($(HAVE_CMOCKA),yes)
	$(MAKE) $(B)/test_dronecan
	AUV_VECTORS=$(VECTORS) ./$(B)/test_dronecan
else
	@echo "SKIP make test-dronecan: cmocka not found (run ./setup.sh)"
endif
sanitize-dronecan:
ifeq ($(HAVE_CMOCKA),yes)
	$(MAKE) $(B)/test_san_dronecan
	ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 AUV_VECTORS=$(VECTORS) ./$(B)/test_san_dronecan
else
	@echo "SKIP make sanitize-dronecan: cmocka not found (run ./setup.sh)"
endif

sanitize:
ifeq ($(HAVE_CMOCKA),yes)
	$(MAKE) $(B)/test_san_double $(B)/test_san_float $(B)/test_san_dronecan
	ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 AUV_VECTORS=$(VECTORS) ./$(B)/test_san_double
	ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 AUV_VECTORS=$(VECTORS) ./$(B)/test_san_float
	ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 AUV_VECTORS=$(VECTORS) ./$(B)/test_san_dronecan
else
	@echo "SKIP make sanitize: cmocka not found (run ./setup.sh)"
endif

# ---- host benchmark ---------------------------------------------------------------------
$(B)/bench_double: tests/bench.c $(B)/libauvcore_double.a
	$(CC) $(ALLCFLAGS) -Wno-missing-prototypes -D_POSIX_C_SOURCE=199309L tests/bench.c $(B)/libauvcore_double.a -o $@ $(LDLIBS)
$(B)/bench_float: tests/bench.c $(B)/libauvcore_float.a
	$(CC) $(ALLCFLAGS) -Wno-missing-prototypes -D_POSIX_C_SOURCE=199309L -DAUV_REAL_FLOAT tests/bench.c $(B)/libauvcore_float.a -o $@ $(LDLIBS)
bench: $(B)/bench_double $(B)/bench_float

# ---- Cortex-M4F -------------------------------------------------------------------------
# -fno-math-errno: sqrtf is the FPU's vsqrt.f32 (the same IEEE result; the library never reads
# errno), not a call into libm's wrapper that sets errno for a negative argument.
M4FLAGS := -mcpu=cortex-m4 -mthumb -mfpu=fpv4-sp-d16 -mfloat-abi=hard -Os -DAUV_MAX_RULES=64 -ffunction-sections \
           -fdata-sections -fstack-usage -fno-math-errno -DAUV_REAL_FLOAT
# The ABI table (src/auv_abi.c) is for the host binding only: not in the firmware image; nor is
# the DroneCAN codec in the two size images (its objects: make m4-dronecan).
M4SRCS := $(filter-out src/auv_abi.c $(DC_SRCS),$(SRCS))
M4OBJ := $(patsubst src/%.c,$(B)/m4/%.o,$(M4SRCS))
# the library's own stack figures (not those of the images linked below, which would be stale
# while the report runs)
M4SU := $(patsubst %.o,%.su,$(M4OBJ))
$(B)/m4/%.o: src/%.c $(HDRS)
	@mkdir -p $(@D)
	$(ARM_CC) $(WARN) $(FPFLAGS) $(M4FLAGS) -Iinclude -Isrc -c $< -o $@
$(B)/m4/auvcore_m4.o: $(M4OBJ)
	$(ARM_CC) $(M4FLAGS) -r -nostdlib $^ -o $@

m4: 
ifeq ($(HAVE_ARM),yes)
	$(MAKE) $(B)/m4/auvcore_m4.o
else
	@echo "SKIP make m4: $(ARM_CC) not found (apt-get install -y --no-install-recommends gcc-arm-none-eabi libnewlib-arm-none-eabi, or run ./setup.sh)"
endif

m4-report:
ifeq ($(HAVE_ARM),yes)
	$(MAKE) $(B)/m4/auvcore_m4.o
	@echo "== Cortex-M4F ($(M4FLAGS)) =="
	@$(ARM_SIZE) -t $(M4OBJ)
	@echo "== core object (relocatable, libm not linked) =="
	@$(ARM_SIZE) $(B)/m4/auvcore_m4.o
	@echo "== stack usage per function (bytes, -fstack-usage) =="
	@cat $(M4SU) | sed 's/^.*src\///' | sort -t'	' -k2 -n -r
	@printf 'max frame: '; cat $(M4SU) | awk -F'\t' '{ if ($$2+0 > m) { m = $$2+0; f = $$1 } } END { print m " bytes (" f ")" }'
	@echo "worst call chain auv_step -> auv_step_dt -> auv_step_rng -> one of: auv_guidance_eval -> auv_path_frame -> derivs; auv_sb_update -> auv_sb_find; auv_sb_target -> auv_sb_lookup_cell -> auv_sb_find; auv_basis_memberships or auv_w_finite -> auv_w_all_finite (+ libm; 0 where inlined):"
	@cat $(M4SU) | awk -F'\t' 'function mx(a, b) { return a > b ? a : b } /:auv_step\t/ {a0=$$2} /:auv_step_dt\t/ {a1=$$2} /:auv_step_rng\t/ {a2=$$2} /:auv_guidance_eval\t/ {b=$$2} /:auv_path_frame\t/ {c=$$2} /_derivs\t/ {d=mx(d, $$2)} /:auv_basis_memberships\t/ {e=$$2} /:auv_w_all_finite\t/ {wp=wp+$$2} /:auv_w_finite\t/ {wp=wp+$$2} /:auv_sb_update\t/ {su=$$2} /:auv_sb_find\t/ {sf=$$2} /:auv_sb_target\t/ {st=$$2} /:auv_sb_lookup_cell\t/ {sl=$$2} END { a = a0+a1+a2; g = a+b+c+d; f = a+mx(e, wp); s = a+mx(su+sf, st+sl+sf); w = mx(mx(g, f), s); printf "  guidance chain %d bytes, fuzzy chain %d bytes, seabed chain %d bytes, worst %d bytes (excluding libm)\n", g, f, s, w }'
	@$(ARM_CC) $(WARN) $(FPFLAGS) $(M4FLAGS) -Iinclude -Isrc tests/m4_main.c $(M4SRCS) -flto -specs=nano.specs -specs=nosys.specs -nostartfiles -Wl,--gc-sections -Wl,-e,main -o $(B)/m4/auv_m4.elf -lm
	@echo "== linked image: core + newlib libm + a minimal main (config + state in .bss) =="
	@$(ARM_SIZE) $(B)/m4/auv_m4.elf
	@echo "  flash = text + data; static RAM = data + bss (the core itself has none: the .bss is main's config and state)"
	@$(ARM_CC) $(WARN) $(FPFLAGS) $(M4FLAGS) -Iinclude -Isrc tests/m4_can_main.c $(M4SRCS) -flto -specs=nano.specs -specs=nosys.specs -nostartfiles -Wl,--gc-sections -Wl,-e,main -o $(B)/m4/auv_m4_can.elf -lm
	@echo "== linked image with the CAN codec: core + servo_codec + servo_units + libm + main =="
	@$(ARM_SIZE) $(B)/m4/auv_m4_can.elf
	@printf '  soft-double routines linked (__aeabi_d*): %s\n' "$$($(ARM_NM) $(B)/m4/auv_m4_can.elf | grep -c ' __aeabi_d' || true)"
	@$(MAKE) --no-print-directory m4-nodouble
	@echo "sizeof on the target (float):"
	@$(ARM_CC) $(WARN) $(M4FLAGS) -Iinclude -Isrc -S tests/m4_sizes.c -o $(B)/m4/m4_sizes.s && grep -E 'auv_sizeof_[a-z]+:|\.word' $(B)/m4/m4_sizes.s | paste - - | awk '{print "  " $$1 " " $$3 " bytes"}'
else
	@echo "SKIP make m4-report: $(ARM_CC) not found (apt-get install -y --no-install-recommends gcc-arm-none-eabi libnewlib-arm-none-eabi, or run ./setup.sh)"
endif

# The integer servo codec and the float unit conversion must not reference a soft-double
# routine (__aeabi_dadd, __aeabi_dmul, __aeabi_d2iz, ...) on the single-precision FPU.
M4_NODOUBLE := $(B)/m4/servo_codec.o $(B)/m4/servo_units.o
m4-nodouble:
ifeq ($(HAVE_ARM),yes)
	@$(MAKE) --no-print-directory -s $(M4_NODOUBLE)
	@echo "== soft-double references (arm-none-eabi-nm -u, __aeabi_d*) =="
	@for o in $(M4_NODOUBLE); do \
	  if $(ARM_NM) -u $$o | grep -q '__aeabi_d'; then \
	    echo "FAIL $$o references soft-double:"; $(ARM_NM) -u $$o | grep '__aeabi_d'; exit 1; \
	  fi; \
	  echo "  $$o: none (undefined symbols: $$($(ARM_NM) -u $$o | awk '{print $$2}' | tr '\n' ' '))"; \
	done
else
	@echo "SKIP make m4-nodouble: $(ARM_CC) not found (run ./setup.sh)"
endif

# The DroneCAN codec for the Cortex-M4F: no floating point at all in dronecan_codec.o (no VFP
# instruction, no __aeabi_* float or double routine), and no soft-double in dronecan_f16.o (its
# float arithmetic is the FPU's).
M4_DC := $(B)/m4/dronecan_codec.o $(B)/m4/dronecan_f16.o
ARM_OBJDUMP ?= arm-none-eabi-objdump
m4-dronecan:
ifeq ($(HAVE_ARM),yes)
	@$(MAKE) --no-print-directory -s $(M4_DC)
	@echo "== DroneCAN codec, Cortex-M4F ($(M4FLAGS)) =="
	@$(ARM_SIZE) $(M4_DC)
	@cat $(patsubst %.o,%.su,$(M4_DC)) | sed 's/^.*src\///' | sort -t'	' -k2 -n -r
	@if $(ARM_NM) -u $(B)/m4/dronecan_codec.o | grep -q '__aeabi_[df]\|__aeabi_[ilu]*2[df]'; then \
	  echo "FAIL dronecan_codec.o references a float routine"; exit 1; fi
	@if $(ARM_OBJDUMP) -d $(B)/m4/dronecan_codec.o | grep -qE '\sv(add|sub|mul|div|mov|cvt|cmp|ldr|str|neg|abs|sqrt)'; then \
	  echo "FAIL dronecan_codec.o has VFP instructions"; exit 1; fi
	@if $(ARM_NM) -u $(B)/m4/dronecan_f16.o | grep -q '__aeabi_d'; then \
	  echo "FAIL dronecan_f16.o references soft-double"; exit 1; fi
	@echo "  dronecan_codec.o: no floating point; dronecan_f16.o: no soft-double (undefined: $$($(ARM_NM) -u $(M4_DC) | awk 'NF == 2 {print $$2}' | sort -u | tr '\n' ' '))"
else
	@echo "SKIP make m4-dronecan: $(ARM_CC) not found (run ./setup.sh)"
endif

# ---- libFuzzer --------------------------------------------------------------------------
$(B)/fuzz_step: tests/fuzz_step.c $(SRCS) $(HDRS)
	@mkdir -p $(B)
	$(CLANG) -std=c99 -g -O1 $(FPFLAGS) -fsanitize=fuzzer,address,undefined -Iinclude -Isrc tests/fuzz_step.c $(SRCS) -o $@ -lm
fuzz:
ifeq ($(HAVE_CLANG),yes)
	$(MAKE) CLANG=$(CLANG) $(B)/fuzz_step
	./$(B)/fuzz_step -max_total_time=$(FUZZ_SECONDS) -max_len=512
else
	@echo "SKIP make fuzz: $(CLANG) with the libFuzzer runtime not found (AUV_SETUP_CLANG=1 ./setup.sh: clang libclang-rt-dev)"
endif

# ---- firmware on QEMU mps2-an386 (processor in the loop) --------------------------------
# targets/mps2-an386/README.md. The core's Cortex-M4F objects (build/m4/, M4FLAGS, no servo
# codec) + startup, board and main of the target + the mavgen C library (generated into
# build/pil/mavlink/ from pymavlink's common.xml at build time, never committed) + newlib-nano's
# libm. Not -flto: the -fstack-usage / -fcallgraph-info figures of the objects are those of the
# image (pil-report's static stack chain). No heap: the link fails on a _sbrk / malloc reference.
#   make pil          build/pil/auv_pil.elf (and auv_pil_bench.elf: the step timed right after a
#                     SysTick interrupt, for tools/bench_pil.py under -icount)
#   make pil-report   sizes, heap check, -fstack-usage, the static worst stack chain
#   make pil-bench    tools/bench_pil.py: instructions per step under QEMU -icount, CPU share
# The 3-D image (issue 24; targets/mps2-an386/README.md "The 3-D image"): the same sources with
# -DAUV_PIL_3D (main.c + main3d.inc: the 6-DOF ODOMETRY, auv_step3, both commands, the path
# message) + lawnmower.c + build/pil/auv_pil3_gen.h (the two planes' vehicles, generated by
# tools/gen_pil3.py from autopilot/data/remus100_6dof.toml at build time, never committed):
#                     build/pil/auv_pil3.elf, auv_pil3_bench.elf (make pil builds them too)
QEMU_ARM ?= qemu-system-arm
PIL_DIR := targets/mps2-an386
PB := $(B)/pil
PIL_SRCS := $(PIL_DIR)/startup.c $(PIL_DIR)/board.c $(PIL_DIR)/main.c
PIL_HDRS := $(PIL_DIR)/board.h $(HDRS)
# the core's float sources (M4SRCS without the servo codec), compiled again here with the call
# graph (-fcallgraph-info=su) for the static stack chain; the same M4FLAGS, the same code
PIL_CORE_SRCS := $(filter-out src/servo_codec.c src/servo_units.c,$(M4SRCS))
PIL_CORE := $(patsubst src/%.c,$(PB)/core/%.o,$(PIL_CORE_SRCS))
PIL_OBJ := $(patsubst $(PIL_DIR)/%.c,$(PB)/%.o,$(PIL_SRCS))
PIL_BENCH_OBJ := $(PB)/startup.o $(PB)/board.o $(PB)/main_bench.o
PIL_MAVLINK := $(PB)/mavlink/common/mavlink.h
# The firmware images are optimised for speed (-O2 after M4FLAGS' -Os: the last -O wins): the
# 3-D step's worst case 28,200 -> 27,000 instructions, 4.82 % of the 5 ms period at CPI 1.5
# instead of 5.04 %, for 3.7 KiB more flash (39.9 KiB, goal < 64 KiB). The size images
# (build/m4: the core library, the CAN image) stay -Os. IEEE semantics are the same
# (-ffp-contract=off, no fast-math): the PIL equivalence tests compare with the host build.
PIL_OPT := -O2
PIL_CFLAGS := $(WARN) $(FPFLAGS) $(M4FLAGS) $(PIL_OPT) -fcallgraph-info=su -Iinclude -Isrc \
              -I$(PIL_DIR) -isystem $(PB)/mavlink
PIL_LDFLAGS := $(M4FLAGS) -specs=nano.specs -nostartfiles -Wl,--gc-sections -T $(PIL_DIR)/link.ld
HAVE_PYMAVLINK = $(shell $(PYTHON) -c 'import pymavlink' >/dev/null 2>&1 && echo yes)
HAVE_QEMU_ARM := $(shell command -v $(QEMU_ARM) >/dev/null 2>&1 && echo yes)
# pymavlink's common.xml, found from the package (deferred: only when the library is generated)
MAVLINK_XML = $(shell $(PYTHON) -c 'import os, pymavlink; print(os.path.join(os.path.dirname(pymavlink.__file__), "dialects", "v20", "common.xml"))')

$(PIL_MAVLINK):
	@rm -rf $(PB)/mavlink
	@mkdir -p $(PB)
	$(PYTHON) -m pymavlink.tools.mavgen --lang C --wire-protocol 2.0 --output $(PB)/mavlink $(MAVLINK_XML) >/dev/null
	@test -f $@

$(PB)/%.o: $(PIL_DIR)/%.c $(PIL_HDRS) $(PIL_MAVLINK)
	@mkdir -p $(@D)
	$(ARM_CC) $(PIL_CFLAGS) -c $< -o $@
$(PB)/core/%.o: src/%.c $(HDRS)
	@mkdir -p $(@D)
	$(ARM_CC) $(WARN) $(FPFLAGS) $(M4FLAGS) -fcallgraph-info=su -Iinclude -Isrc -c $< -o $@
$(PB)/main_bench.o: $(PIL_DIR)/main.c $(PIL_HDRS) $(PIL_MAVLINK)
	@mkdir -p $(@D)
	$(ARM_CC) $(PIL_CFLAGS) -DAUV_PIL_TICK_SYNC -c $< -o $@

# ---- the 3-D image ----
PIL3_GEN := $(PB)/auv_pil3_gen.h
PIL3_HDRS := $(PIL_HDRS) $(PIL_DIR)/main3d.inc $(PIL_DIR)/lawnmower.h $(PIL3_GEN)
PIL3_OBJ := $(PB)/startup.o $(PB)/board.o $(PB)/main3.o $(PB)/lawnmower.o
PIL3_BENCH_OBJ := $(PB)/startup.o $(PB)/board.o $(PB)/main3_bench.o $(PB)/lawnmower.o
$(PIL3_GEN): ../tools/gen_pil3.py ../autopilot/vehicle6.py ../autopilot/data/remus100_6dof.toml
	@mkdir -p $(@D)
	$(PYTHON) ../tools/gen_pil3.py $@
$(PB)/lawnmower.o: $(PIL_DIR)/lawnmower.c $(PIL_DIR)/lawnmower.h
	@mkdir -p $(@D)
	$(ARM_CC) $(PIL_CFLAGS) -c $< -o $@
$(PB)/main3.o: $(PIL_DIR)/main.c $(PIL3_HDRS) $(PIL_MAVLINK)
	@mkdir -p $(@D)
	$(ARM_CC) $(PIL_CFLAGS) -I$(PB) -DAUV_PIL_3D -c $< -o $@
$(PB)/main3_bench.o: $(PIL_DIR)/main.c $(PIL3_HDRS) $(PIL_MAVLINK)
	@mkdir -p $(@D)
	$(ARM_CC) $(PIL_CFLAGS) -I$(PB) -DAUV_PIL_3D -DAUV_PIL_TICK_SYNC -c $< -o $@
$(PB)/auv_pil3.elf: $(PIL3_OBJ) $(PIL_CORE) $(PIL_DIR)/link.ld
	$(ARM_CC) $(PIL_LDFLAGS) -Wl,-Map=$(PB)/auv_pil3.map $(PIL3_OBJ) $(PIL_CORE) -o $@ -lm
	@if $(ARM_NM) $@ | grep -qwE '_sbrk|_sbrk_r|malloc|_malloc_r|free|_free_r|realloc'; then \
	  echo "FAIL $@ links a heap:"; $(ARM_NM) $@ | grep -wE '_sbrk|_sbrk_r|malloc|_malloc_r|free|_free_r|realloc'; rm -f $@; exit 1; fi
$(PB)/auv_pil3_bench.elf: $(PIL3_BENCH_OBJ) $(PIL_CORE) $(PIL_DIR)/link.ld
	$(ARM_CC) $(PIL_LDFLAGS) $(PIL3_BENCH_OBJ) $(PIL_CORE) -o $@ -lm
	@if $(ARM_NM) $@ | grep -qwE '_sbrk|_sbrk_r|malloc|_malloc_r|free|_free_r|realloc'; then \
	  echo "FAIL $@ links a heap"; rm -f $@; exit 1; fi

# link, then refuse an image with a heap (malloc, _sbrk) or a call into the semihosting console
$(PB)/auv_pil.elf: $(PIL_OBJ) $(PIL_CORE) $(PIL_DIR)/link.ld
	$(ARM_CC) $(PIL_LDFLAGS) -Wl,-Map=$(PB)/auv_pil.map $(PIL_OBJ) $(PIL_CORE) -o $@ -lm
	@if $(ARM_NM) $@ | grep -qwE '_sbrk|_sbrk_r|malloc|_malloc_r|free|_free_r|realloc'; then \
	  echo "FAIL $@ links a heap:"; $(ARM_NM) $@ | grep -wE '_sbrk|_sbrk_r|malloc|_malloc_r|free|_free_r|realloc'; rm -f $@; exit 1; fi
$(PB)/auv_pil_bench.elf: $(PIL_BENCH_OBJ) $(PIL_CORE) $(PIL_DIR)/link.ld
	$(ARM_CC) $(PIL_LDFLAGS) $(PIL_BENCH_OBJ) $(PIL_CORE) -o $@ -lm
	@if $(ARM_NM) $@ | grep -qwE '_sbrk|_sbrk_r|malloc|_malloc_r|free|_free_r|realloc'; then \
	  echo "FAIL $@ links a heap"; rm -f $@; exit 1; fi

pil:
ifeq ($(HAVE_ARM),yes)
ifeq ($(HAVE_PYMAVLINK),yes)
	@$(MAKE) --no-print-directory $(PB)/auv_pil.elf $(PB)/auv_pil_bench.elf $(PB)/auv_pil3.elf \
	  $(PB)/auv_pil3_bench.elf
else
	@echo "SKIP make pil: pymavlink not importable by $(PYTHON) (its mavgen generates the MAVLink C library; ./tools/setup)"
endif
else
	@echo "SKIP make pil: $(ARM_CC) not found (apt-get install -y --no-install-recommends gcc-arm-none-eabi libnewlib-arm-none-eabi, or run ./setup.sh)"
endif

pil-report:
ifeq ($(HAVE_ARM),yes)
ifeq ($(HAVE_PYMAVLINK),yes)
	@$(MAKE) --no-print-directory $(PB)/auv_pil.elf
	$(PYTHON) ../tools/bench_pil.py --static --no-build
else
	@echo "SKIP make pil-report: pymavlink not importable by $(PYTHON) (./tools/setup)"
endif
else
	@echo "SKIP make pil-report: $(ARM_CC) not found (run ./setup.sh)"
endif

pil-bench:
ifeq ($(HAVE_ARM)$(HAVE_QEMU_ARM),yesyes)
ifeq ($(HAVE_PYMAVLINK),yes)
	@$(MAKE) --no-print-directory $(PB)/auv_pil.elf $(PB)/auv_pil_bench.elf
	$(PYTHON) ../tools/bench_pil.py
else
	@echo "SKIP make pil-bench: pymavlink not importable by $(PYTHON) (./tools/setup)"
endif
else
	@echo "SKIP make pil-bench: $(ARM_CC) or $(QEMU_ARM) not found (run ./setup.sh)"
endif

gen-check:
	$(PYTHON) ../tools/gen_c_params.py --check

clean:
	rm -rf $(B)
