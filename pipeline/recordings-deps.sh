#!/usr/bin/env bash
# recordings.mk's helper: prints the makefile fragment describing the recordings under REC, and
# keeps OUT/.args/<step> holding each step's options (rewritten only when they change, so a
# changed FUSE_ARGS, model or headmon version rebuilds that step and what follows it).
#
#   recordings-deps.sh REC OUT      (the options come in the environment: ARGS_<step>)
#
# Folder names may hold spaces: make's name for a recording is the folder name with each space
# as '_' (that is also its output folder), and prerequisites are written with escaped spaces.
# Every file of NAME/sd/ is a prerequisite of its ingest, whatever the case of its name.
set -euo pipefail
rec=$1 out=$2
esc() { local s=${1//\\/\\\\}; s=${s// /\\ }; s=${s//:/\\:}; s=${s//\$/\$\$}; printf '%s' "${s//#/\\#}"; }
mkdir -p "$out/.args"
for step in ingest calibrate fuse classify laps stats report tables; do
  var="ARGS_$step"
  want=${!var-}
  f="$out/.args/$step"
  if [ ! -f "$f" ] || [ "$(cat "$f")" != "$want" ]; then printf '%s' "$want" >"$f.tmp" && mv "$f.tmp" "$f"; fi
done
names=()
[ -d "$rec" ] || { echo "\$(error REC=$rec: no such folder of recordings)"; exit 0; }
while IFS= read -r -d '' sd; do
  folder=${sd%/sd}; folder=${folder#"$rec"/}
  [ "$folder" = "${folder%%/*}" ] || continue
  name=${folder// /_}
  names+=("$name")
  printf 'src.%s := %s\n' "$name" "$(printf '%s' "$folder" | sed 's/\$/$$/g')"
  deps=()
  while IFS= read -r -d '' f; do deps+=("$(esc "$f")"); done < <(find "$sd" -maxdepth 1 -type f -print0 | sort -z)
  printf 'deps.%s := %s\n' "$name" "$(esc "$sd") ${deps[*]-}"
  if [ -f "$rec/$folder/cal.json" ]; then
    printf 'cal.%s := %s\n' "$name" "$(esc "$rec/$folder/cal.json")"
  fi
  if [ -f "$rec/$folder/analyses" ]; then
    printf 'analyses.%s := %s\n' "$name" "$(tr -s '\n\t' '  ' <"$rec/$folder/analyses")"
  fi
done < <(find "$rec" -mindepth 2 -maxdepth 2 -type d -name sd -print0 | sort -z)
echo "NAMES := ${names[*]-}"
