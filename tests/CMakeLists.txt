# tests/: tests that cross modules or drive the tools and scripts. Unit tests live beside the
# code they test (model/*_test.cc, common/*_test.cc, ...).

add_executable(loflat_integration_tests converted_checkpoint_test.cc)
target_link_libraries(loflat_integration_tests PRIVATE loflat_inference loflat_synthetic
                      GTest::gtest GTest::gtest_main)
target_compile_definitions(loflat_integration_tests PRIVATE
                           LOFLAT_SHARED_DIR_DEFAULT="${LOFLAT_SHARED_DIR}")
loflat_link_openblas_first(loflat_integration_tests)
get_property(pch_owner GLOBAL PROPERTY LOFLAT_TORCH_TEST_PCH)
target_precompile_headers(loflat_integration_tests REUSE_FROM ${pch_owner})

# The LoFTR checkpoint converter end to end: a checkpoint with the official key names and
# shapes -> scripts/convert_loftr_ckpt.py -> loaded strictly into the `loftr` preset.
add_test(NAME converter.loftr_checkpoint_loads_into_loftr_preset
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/converter_roundtrip.sh
                 ${PROJECT_SOURCE_DIR} ${LOFLAT_SHARED_DIR} ${CMAKE_CURRENT_BINARY_DIR}/converter
                 $<TARGET_FILE:loflat_integration_tests>)
set_tests_properties(converter.loftr_checkpoint_loads_into_loftr_preset PROPERTIES
                     SKIP_RETURN_CODE 77)

# Command-line behaviour: exit codes and messages for bad input, and the README's demo job.
set(MATCH $<TARGET_FILE:loflat_match>)
set(BENCH $<TARGET_FILE:loflat_bench>)
set(SYNTH $<TARGET_FILE:loflat_synth_pair>)
set(NOWHERE ${CMAKE_CURRENT_BINARY_DIR}/no_such_dir)
loflat_cli_test(match_missing_image 1 "does not exist" ${MATCH} ${NOWHERE}/a.png ${NOWHERE}/b.png)
loflat_cli_test(match_one_image 2 "expected two images" ${MATCH} a.png)
loflat_cli_test(match_bad_threshold 2 "threshold must be a number" ${MATCH} a b --threshold 2)
loflat_cli_test(match_unknown_option 2 "unknown option --colour" ${MATCH} a b --colour)
loflat_cli_test(match_help 0 "usage: loflat_match" ${MATCH} --help)
loflat_cli_test(bench_bad_size 2 "size must be WxH" ${BENCH} --size 10x10)
loflat_cli_test(bench_unknown_config 1 "unknown model config" ${BENCH} --config loflat-xl)
loflat_cli_test(synth_bad_size 2 "size" ${SYNTH} ${NOWHERE} --size 0x5)

add_test(NAME cli.demo_pair_match_and_picture
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/demo_smoke.sh ${SYNTH} ${MATCH}
                 ${CMAKE_CURRENT_BINARY_DIR}/demo)

# loflat_colmap_match under bad input and hostile conditions, from real photos (skipped without
# ../shared/data): link loops, truncated JPEGs, absurd sizes, damaged rows, two writers, kills.
add_test(NAME cli.colmap_match_robustness
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/colmap_match_robustness.sh
                 $<TARGET_FILE:loflat_colmap_match> ${MATCH} $<TARGET_FILE:loflat_eval_pairs>
                 ${CMAKE_CURRENT_BINARY_DIR}/robustness ${LOFLAT_SHARED_DIR})
set_tests_properties(cli.colmap_match_robustness PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 600)

# loflat_colmap_match with a COLMAP newer than Debian's (LOFLAT_COLMAP_NEW=PREFIX/bin/colmap, built
# by scripts/build_colmap.sh; skipped without it): its feature_extractor's database matched with
# --overwrite, a database created at its version, and database_merger, each mapped by its mapper.
add_test(NAME cli.colmap_match_newer_colmap
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/newer_colmap_e2e.sh ${PROJECT_BINARY_DIR}
                 ${CMAKE_CURRENT_BINARY_DIR}/newer_colmap ${LOFLAT_SHARED_DIR})
set_tests_properties(cli.colmap_match_newer_colmap PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 900)

# Sharded matching (plan, shards in any order, merge) gives the unsharded run's database, table
# for table, also after a shard or the merge is killed mid-run (skipped without ../shared/data).
add_test(NAME colmap_match.sharded_equals_unsharded
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/sharded_match_equality.sh
                 $<TARGET_FILE:loflat_colmap_match> ${CMAKE_CURRENT_BINARY_DIR}/sharded
                 ${LOFLAT_SHARED_DIR})
set_tests_properties(colmap_match.sharded_equals_unsharded PROPERTIES SKIP_RETURN_CODE 77
                     TIMEOUT 300)

# Sharded matching through a real single-node Slurm started by the test (munged, slurmctld,
# slurmd in a temporary folder): 3 shards, a shard requeued mid-run, a shard cancelled and
# resubmitted; the merged databases equal the unsharded one (skipped where Slurm cannot start).
add_test(NAME colmap_match.slurm_sharded_equals_unsharded
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/slurm_sharded_match.sh ${PROJECT_BINARY_DIR}
                 ${CMAKE_CURRENT_BINARY_DIR}/slurm ${LOFLAT_SHARED_DIR})
set_tests_properties(colmap_match.slurm_sharded_equals_unsharded PROPERTIES SKIP_RETURN_CODE 77
                     TIMEOUT 300 RUN_SERIAL TRUE)
