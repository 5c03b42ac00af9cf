#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# The whole test suite: installs what is missing, builds everything and runs
# every test with CTest, then a short pass of each fuzz target
# (scripts/fuzz.sh 30). Tests that need ../shared skip when it is absent.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
"$root/scripts/build.sh"
(cd "$root/build" && ctest --output-on-failure -j "$(nproc)" --timeout 300)
"$root/scripts/fuzz.sh" 30
