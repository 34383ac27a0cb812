#!/usr/bin/env bash
# The demo behind `make demo`: simulate -> ingest -> calibrate -> fuse -> laps -> classify -> stats -> report.
# Every stage runs; a failing one stops the demo (set -e) with its own error line.
set -euo pipefail
DEMO=${DEMO:-demo}
SEED=${SEED:-1}
mkdir -p "$DEMO"
say() { echo "demo: $*"; }
start=$(date +%s)

say "simulating a calibration, a skating and an activity session in $DEMO/sim"
headmon -q simulate calibration -o "$DEMO/sim/calibration" --seed "$SEED"
headmon -q simulate skate -o "$DEMO/sim/skate" --seed "$SEED"
# the activity session takes the device off for 20 min midway (on a table): non-wear in its activities and report
headmon -q simulate activities -o "$DEMO/sim/activities" --seed "$SEED" --off-s 1200
outputs=()
for s in skate activities; do headmon -q ingest "$DEMO/sim/$s/sd" -o "$DEMO/$s.raw.mcap"; done
for p in "$DEMO"/sim/calibration/*/; do n=$(basename "$p"); headmon -q ingest "$p/sd" -o "$DEMO/cal-$n.raw.mcap"; done
outputs+=("$DEMO/skate.raw.mcap")
headmon -q calibrate fit --method six-pose "$DEMO/cal-six-pose.raw.mcap" -o "$DEMO/cal.json"
headmon -q calibrate fit --method turntable "$DEMO/cal-turntable.raw.mcap" --reference "$DEMO/sim/calibration/turntable/truth.parquet" --update "$DEMO/cal.json"
# magnetometer: the multi-pose session spans 3-D field directions, the rotation session adds the
# thesis heading check; 54.5 uT is the simulated site's total field intensity (Montreal, WMM2010)
headmon -q calibrate fit --method mag "$DEMO/cal-multi-pose.raw.mcap" "$DEMO/cal-mag.raw.mcap" --field-ut 54.5 --update "$DEMO/cal.json"
# the thesis's own method (§4.1.3, against the gyro heading) on the rotation session, beside the ellipsoid
headmon -q calibrate fit --method mag-gyro "$DEMO/cal-mag.raw.mcap" --update "$DEMO/cal.json" -o "$DEMO/cal-mag-gyro.json"
for c in cal cal-mag-gyro; do say "$(headmon calibrate show "$DEMO/$c.json" | grep '^mag (')"; done
for s in skate activities; do headmon -q calibrate apply "$DEMO/$s.raw.mcap" --cal "$DEMO/cal.json" -o "$DEMO/$s.imu.mcap"; done
imu_skate="$DEMO/skate.imu.mcap"; imu_act="$DEMO/activities.imu.mcap"
outputs+=("$DEMO/cal.json")
headmon -q fuse "$imu_skate" -o "$DEMO/skate.fused.mcap"
headmon -q fuse "$imu_act" -o "$DEMO/activities.fused.mcap"
outputs+=("$DEMO/skate.fused.mcap")
headmon -q laps "$DEMO/skate.fused.mcap" -o "$DEMO/laps.parquet" --speed-out "$DEMO/speed.mcap"
outputs+=("$DEMO/laps.parquet" "$DEMO/speed.mcap")
# the built-in model headmon-default (trained on other simulated subjects), checked against the truth
headmon -q classify predict "$DEMO/activities.fused.mcap" -o "$DEMO/activities.parquet"
say "activities vs the simulated truth: $(headmon -q classify evaluate "$DEMO/activities.fused.mcap" \
  --labels "$DEMO/sim/activities/truth.parquet" --model headmon-default | tail -n 1)"
outputs+=("$DEMO/activities.parquet")
# head-motion statistics per activity (Carriot et al. 2014); the report's summary shows them
# non-wear left out of every scope; --daily: wear time, valid days and the day's summary (the simulated
# site is Montreal: its calendar days)
headmon stats "$DEMO/activities.fused.mcap" --activities "$DEMO/activities.parquet" -o "$DEMO/stats.parquet" --spectra "$DEMO/spectra.parquet" \
  --daily "$DEMO/daily.parquet" --tz America/Montreal 2>&1 | { grep -E 'non-wear:|daily.parquet:|^  [0-9]{4}-[0-9]{2}-[0-9]{2}:' || true; } \
  | sed -e 's/^ *//' -e 's/^/demo: /'
outputs+=("$DEMO/stats.parquet" "$DEMO/spectra.parquet" "$DEMO/daily.parquet")
headmon -q report "${outputs[@]}" "$DEMO/activities.fused.mcap" -o "$DEMO/report.html" \
  --title "headmon demo: a skating session and an activities day"
say "done in $(( $(date +%s) - start )) s; outputs in $DEMO/:"
ls -1 "$DEMO" | sed 's/^/  /'
# the last line says where to look
say "report: $DEMO/report.html (open it in a browser)"
