#!/usr/bin/env bash
# The main job on the bundled sample, as a field team runs it: look at the site, plan an
# informative survey for the Sparus II that starts and ends at the boat (launch and recovery)
# and keeps clear of a mooring field and a cable corridor, check it, write the dive files and the
# figures. Run through `make demo`. Every setting can be changed from the environment, e.g.
#   BATHY=my_site.tif BUDGET=4000 LAUNCH=42.25,-70.70 AVOID=my_zones.geojson make demo
# (LAUNCH= or AVOID= empty: the informative start, no zones).
set -euo pipefail
PY=${PY:-python3}
BATHY=${BATHY:-samples/duxbury_hull_5m.tif}
BUDGET=${BUDGET:-2500}
ITERATIONS=${ITERATIONS:-3000}
RESTARTS=${RESTARTS:-3}
SEED=${SEED:-0}
LAUNCH=${LAUNCH-42.243922,-70.705927}
AVOID=${AVOID-samples/duxbury_no_go.geojson}
OUT=${OUT:-demo-output}
auv() { "$PY" -m auvmission "$@"; }
step() { printf '\n== %s\n' "$*"; }
field=()
if [ -n "$LAUNCH" ]; then field+=(--launch "$LAUNCH" --recover launch); fi
if [ -n "$AVOID" ]; then field+=(--avoid "$AVOID"); fi

mkdir -p "$OUT"
step "1. The site"
auv info "$BATHY"

step "2. Plan an informative survey (InfoRRT, ${BUDGET} m, Sparus II limits, launch and recovery at the boat, no-go zones)"
auv plan "$BATHY" --vehicle sparus2 --budget "$BUDGET" --planner rrt --iterations "$ITERATIONS" \
    --restarts "$RESTARTS" --seed "$SEED" "${field[@]}" -o "$OUT/plan.geojson" --overwrite

step "3. Export the Sparus II dive (COLA2 XML); the validator gates the write (the plan knows its bathymetry and zones)"
auv export "$OUT/plan.geojson" --vehicle sparus2 -o "$OUT/dive_sparus2.xml" --overwrite

step "4. The same survey for a BlueROV2 (ArduSub .waypoints, depth mode) and as CSV"
auv export "$OUT/plan.geojson" --vehicle bluerov2 -o "$OUT/dive_bluerov2.waypoints" --overwrite
auv export "$OUT/plan.geojson" --vehicle sparus2 -o "$OUT/waypoints.csv" --overwrite

step "5. Pre-dive check of the file the Sparus II will load"
# the launch and recovery the dive is checked against (the report gives their lat/lon), and
# the zones
avoid_opts=()
if [ -n "$AVOID" ]; then avoid_opts+=(--avoid "$AVOID"); fi
if [ -n "$LAUNCH" ]; then avoid_opts+=(--launch "$LAUNCH" --recover launch); fi
auv validate "$OUT/dive_sparus2.xml" --bathy "$BATHY" --vehicle sparus2 "${avoid_opts[@]}" \
    --json "$OUT/validation_sparus2.json" --profile "$OUT/profile_sparus2.png" \
    --report "$OUT/report.html" --overwrite

step "6. Figures"
auv plot "$OUT/plan.geojson" -o "$OUT/plan_map.png" --overwrite
auv plot "$OUT/plan.geojson" --zoom -o "$OUT/plan_map_zoom.png" --overwrite
auv plot "$OUT/plan.geojson" --kind feature-distance -o "$OUT/feature_distance.png" --overwrite

step "Done: files in $OUT/"
ls -l "$OUT"
