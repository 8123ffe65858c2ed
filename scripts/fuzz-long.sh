#!/usr/bin/env bash
# The long fuzz job, separate from the fast suite: every parser's fuzzer at EHC_FUZZ_CASES cases
# (default ten million), in the test profile (optimised: see Cargo.toml), each printing the cases it ran and what came out.
#   scripts/fuzz-long.sh            # 10M cases per parser
#   EHC_FUZZ_CASES=1000000 EHC_FUZZ_SEED=0x1234 scripts/fuzz-long.sh
# A failure prints EHC_FUZZ_SEED and the case number, which reproduce it alone.
set -euo pipefail
cd "$(dirname "$0")/.."
export EHC_FUZZ_CASES="${EHC_FUZZ_CASES:-10000000}"
run() {
    echo "== $1: $EHC_FUZZ_CASES cases"
    shift
    cargo test --locked "$@" -- --exact --nocapture --test-threads 1 2>&1 \
        | grep -E "cases in|frames|outcomes|^\{|fuzz failure|panicked|test result" || true
}
run "XBee streams" -p ehc_tag_radio --lib fuzzing::tests::mutated_and_random_xbee_streams_keep_the_decoder_invariants
run "tag payloads" -p ehc_tag_radio --lib fuzzing::tests::mutated_and_random_payloads_are_never_accepted_unless_genuine
run "NMEA sentences" -p ehc_gps --lib fuzzing::tests::mutated_and_random_sentences_keep_the_parser_invariants
run "MAVLink streams" -p ehc_mavlink --lib fuzzing::tests::mutated_and_random_mavlink_streams_keep_the_decoder_invariants
run "config overlays" --test it config_fuzz::mutated_scenario_overlays_are_loaded_or_refused_by_name_never_panic
