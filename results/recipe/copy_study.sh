#!/usr/bin/env bash
# copy_study.sh SRC DEST: a study's small outputs (never weights, checkpoints or replay).
set -eu
mkdir -p "$2"
for f in "$1"/*; do
  case "$f" in
    *.safetensors|*.log|*.tmp) ;;
    *.csv|*.toml|*.json|*.md|*.png) cp "$f" "$2"/ ;;
  esac
done
