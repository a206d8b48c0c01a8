#!/usr/bin/env bash
# Builds the Nordland .npy files of docs/data.md from the release's image
# frames: one uint8 row per 64 x 32 grey frame, sorted by file name.
#
#   nordland_images.sh SUMMER_DIR WINTER_DIR [OUT_DIR]
#   nordland_images.sh --fetch ARCHIVE_URL [OUT_DIR]
#
# --fetch downloads an archive (.zip, .tar, .tar.gz) with curl (any URL curl
# takes, file:// included), unpacks it and uses the first directories whose
# names contain "summer" and "winter". The release has moved between hosts
# over the years; docs/data.md says where it comes from. OUT_DIR (default
# data/nordland) gets summer_pixels_u8.npy, winter_pixels_u8.npy and the
# frame lists summer_files.txt, winter_files.txt.
# DELTAMAP_BIN: the CLI (default build/clients/deltamap).
set -euo pipefail
BIN="${DELTAMAP_BIN:-build/clients/deltamap}"
usage() { sed -n '2,14p' "$0" >&2; exit 2; }
[[ $# -ge 1 ]] || usage
if [[ "$1" == "--fetch" ]]; then
  [[ $# -ge 2 ]] || usage
  url="$2" out="${3:-data/nordland}"
  mkdir -p "$out/download"
  archive="$out/download/$(basename "${url%%\?*}")"
  echo "fetching $url" >&2
  curl -fL --retry 3 -o "$archive" "$url"
  case "$archive" in
    *.zip) (cd "$out/download" && python3 -m zipfile -e "$(basename "$archive")" .) ;;
    *.tar|*.tar.gz|*.tgz) tar -xf "$archive" -C "$out/download" ;;
    *) echo "unknown archive type: $archive (.zip, .tar, .tar.gz)" >&2; exit 1 ;;
  esac
  summer=$(find "$out/download" -type d -iname '*summer*' | sort | head -1)
  winter=$(find "$out/download" -type d -iname '*winter*' | sort | head -1)
  [[ -n "$summer" && -n "$winter" ]] || { echo "no summer/winter directories in $archive" >&2; exit 1; }
else
  [[ $# -ge 2 ]] || usage
  summer="$1" winter="$2" out="${3:-data/nordland}"
fi
mkdir -p "$out"
for season in summer winter; do
  dir=$([[ $season == summer ]] && echo "$summer" || echo "$winter")
  "$BIN" convert "$dir" "$out/${season}_pixels_u8.npy" --size 64x32 --list "$out/${season}_files.txt"
done
ns=$(wc -l <"$out/summer_files.txt") nw=$(wc -l <"$out/winter_files.txt")
if [[ "$ns" != "$nw" ]]; then
  echo "summer has $ns frames, winter $nw: the ground truth (frame identity) needs the same number" >&2
  exit 1
fi
echo "$out: summer_pixels_u8.npy and winter_pixels_u8.npy, $ns frames each, 2048 uint8 values per frame"
