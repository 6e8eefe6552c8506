#!/bin/sh
# Build and run all benchmarks, print one table (see bench/README.md).
set -e
cd "$(dirname "$0")/.."
exec "${PYTHON:-python}" bench/run_all.py "$@"
