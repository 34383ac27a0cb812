# headmon folder pipeline: every recording under $(REC)/NAME/ becomes $(OUT)/NAME/report.html.
#
#   make -f recordings.mk REC=rec OUT=out -j4        # all recordings, four stages at a time
#   make -f recordings.mk REC=rec OUT=out out/sk1/report.html     # one recording
#   make -f recordings.mk REC=rec OUT=out -n         # what would run
#
# Layout (one folder per recording; NAME is the folder's name, without spaces):
#
#   $(REC)/NAME/sd/*.hmlog          the device's SD-card log files (required)
#   $(REC)/NAME/cal.json            optional: this device's calibration (else $(CAL), else none)
#   $(REC)/NAME/analyses            optional: words among "laps activities" (else $(ANALYSES))
#
# MODEL: the activity model, a JSON file from `headmon classify train` or a built-in name
# (default headmon-default: six activities and still, trained on simulated subjects).
#
#   $(OUT)/NAME/raw.mcap            headmon ingest       $(REC)/NAME/sd/
#   $(OUT)/NAME/imu.mcap            headmon calibrate apply   (only with a calibration)
#   $(OUT)/NAME/fused.mcap          headmon fuse
#   $(OUT)/NAME/laps.parquet        headmon laps  (+ speed.mcap)      when "laps" is asked for
#   $(OUT)/NAME/activities.parquet  headmon classify predict          when "activities" is
#   $(OUT)/NAME/report.html         headmon report of all of the above
#
# Every stage writes through a temporary file renamed into place, so an interrupted run
# never leaves a target that looks up to date; touching one recording's input rebuilds that
# recording's chain only, and `make -j` runs recordings (and independent stages) in parallel.
#
# Cron-friendly: quiet when stderr is not a terminal (set V=1 for a line per step anyway),
# every step's output goes to $(OUT)/NAME/log/STEP.log and one line per step to $(LOG); a
# failing step prints its log to stderr and make exits non-zero. For example:
#
#   15 2 * * *  cd /data && make -s -f recordings.mk -j2 -k || mail -s "headmon failed" me@example.org < out/pipeline.log
#
# The makefile ships inside the package: `python -c "import headmon, pathlib;
# print(pathlib.Path(headmon.__file__).with_name('recordings.mk'))"` prints its path.

REC      ?= rec
OUT      ?= out
HEADMON  ?= headmon
CAL      ?=
MODEL    ?= headmon-default
ANALYSES ?= laps activities
INGEST_ARGS   ?=
CALIB_ARGS    ?=
FUSE_ARGS     ?=
LAPS_ARGS     ?=
CLASSIFY_ARGS ?=
REPORT_ARGS   ?=
LOG      ?= $(OUT)/pipeline.log
V        ?= $(if $(shell [ -t 2 ] && echo tty),1,0)

SHELL := /bin/bash
.SUFFIXES:
.DELETE_ON_ERROR:
.SECONDARY:
.SECONDEXPANSION:

NAMES   := $(sort $(patsubst $(REC)/%/sd,%,$(wildcard $(REC)/*/sd)))
REPORTS := $(foreach n,$(NAMES),$(OUT)/$(n)/report.html)

# A model given as a file is a prerequisite (and shown in the report); a built-in name is not.
MODEL_FILE := $(wildcard $(MODEL))

# per-recording settings
cal_of      = $(or $(wildcard $(REC)/$(1)/cal.json),$(CAL))
imu_of      = $(if $(call cal_of,$(1)),$(OUT)/$(1)/imu.mcap,$(OUT)/$(1)/raw.mcap)
analyses_of = $(or $(strip $(file <$(REC)/$(1)/analyses)),$(ANALYSES))
report_in   = $(OUT)/$(1)/raw.mcap $(if $(call cal_of,$(1)),$(OUT)/$(1)/imu.mcap $(call cal_of,$(1))) \
              $(OUT)/$(1)/fused.mcap \
              $(if $(filter laps,$(call analyses_of,$(1))),$(OUT)/$(1)/laps.parquet $(OUT)/$(1)/speed.mcap) \
              $(if $(filter activities,$(call analyses_of,$(1))),$(OUT)/$(1)/activities.parquet $(MODEL_FILE))

# run STEP,NAME,COMMAND: the command's output into the step log, one line into $(LOG);
# on failure the step log goes to stderr and the recipe fails.
define run
@mkdir -p $(OUT)/$(2)/log; \
 steplog=$(OUT)/$(2)/log/$(1).log; \
 [ "$(V)" = 1 ] && printf '  %-9s %s\n' '$(1)' '$(2)' >&2; \
 start=$$(date +%s); \
 if ( set -o pipefail; echo "+ $(3)"; $(3) ) >"$$steplog" 2>&1; then \
   echo "$$(date -u +%FT%TZ) ok   $(2) $(1) $$(( $$(date +%s) - start ))s" >>$(LOG); \
 else rc=$$?; \
   echo "$$(date -u +%FT%TZ) FAIL $(2) $(1) exit $$rc (see $$steplog)" >>$(LOG); \
   { echo "headmon pipeline: $(1) of $(2) failed (exit $$rc); $$steplog:"; sed 's/^/  /' "$$steplog"; } >&2; \
   exit $$rc; \
 fi
endef

.PHONY: all list clean-outputs
# (a recipe, so that an up-to-date run prints nothing, not "Nothing to be done": cron mails output)
all: $(REPORTS)
	@:

list:
	@$(foreach n,$(NAMES),echo '$(n): $(strip $(call analyses_of,$(n)))';) true

$(OUT)/%/raw.mcap: $$(wildcard $(REC)/%/sd/*.hmlog) $(REC)/%/sd
	$(call run,ingest,$*,$(HEADMON) -q ingest $(REC)/$*/sd -o $@ $(INGEST_ARGS))

$(OUT)/%/imu.mcap: $(OUT)/%/raw.mcap $$(call cal_of,$$*)
	$(call run,calibrate,$*,$(HEADMON) -q calibrate apply $< --cal $(call cal_of,$*) -o $@ $(CALIB_ARGS))

$(OUT)/%/fused.mcap: $$(call imu_of,$$*)
	$(call run,fuse,$*,$(HEADMON) -q fuse $< -o $@ $(FUSE_ARGS))

# one run writes both (a multi-target pattern rule is one recipe in GNU make)
$(OUT)/%/laps.parquet $(OUT)/%/speed.mcap: $(OUT)/%/fused.mcap
	$(call run,laps,$*,$(HEADMON) -q laps $< -o $(OUT)/$*/laps.parquet --speed-out $(OUT)/$*/speed.mcap $(LAPS_ARGS))

$(OUT)/%/activities.parquet: $(OUT)/%/fused.mcap $(MODEL_FILE)
	$(call run,classify,$*,$(HEADMON) -q classify predict $< --model $(MODEL) -o $@ $(CLASSIFY_ARGS))

$(OUT)/%/report.html: $$(call report_in,$$*)
	$(call run,report,$*,$(HEADMON) -q report $(call report_in,$*) -o $@ $(REPORT_ARGS))

clean-outputs:
	rm -rf $(foreach n,$(NAMES),$(OUT)/$(n)) $(LOG)
