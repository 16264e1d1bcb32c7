#!/usr/bin/env bash
# The stiff and extreme scenes of cases/stress/ (issue 13), each a Table 1 run with one change,
# through jobs/table1.sh: a line per scene and OUT/table1.md.
#   bash jobs/stress.sh [OUT_DIR] [GRAINS] [SCENES]
#     OUT_DIR default out/stress; GRAINS default 400 (a dry packing of that many grains by the
#     protocol of cases/dry-packing.toml; 3000 is the case files' own packing); SCENES default all.
set -euo pipefail
cd "$(dirname "$0")/.."
ALL="k0-100 soft stiff narrow-throats suction-1e5 no-air-entry r-max rigid-closing"
CASE_DIR=cases/stress exec bash jobs/table1.sh "${1:-out/stress}" "${2:-400}" "${3:-$ALL}"
