#!/bin/bash
# The runner of test binaries in .ci/run (CARGO_TARGET_<triple>_RUNNER): each test's time
# in the log (`test name ... ok <12.345s>`), so that CI can name its slowest tests.
# libtest's --report-time is unstable; RUSTC_BOOTSTRAP=1, set here for the test binary
# alone, lets a stable build take it. Nothing is compiled differently.
exe=$1
shift
RUSTC_BOOTSTRAP=1 exec "$exe" "$@" -Z unstable-options --report-time
