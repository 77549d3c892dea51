# colmap/: the COLMAP front end: the database (the schemas of COLMAP 3.8-3.13), cameras and image
# registration, pair selection, keypoint merging, geometric verification and loflat_colmap_match.
find_package(SQLite3 REQUIRED)

# --- database layer (SQLite + OpenCV, no LibTorch) ---
# COLMAP's camera model table, shared with sfm/ (no dependencies).
add_library(loflat_camera_models camera_models.cc)
target_include_directories(loflat_camera_models PUBLIC ${PROJECT_SOURCE_DIR})

add_library(loflat_colmap_db
  sqlite_statement.cc sqlite_connection.cc database_schema.cc database_schema_frames.cc
  database_schema_release.cc colmap_database.cc exif.cc image_registration.cc)
target_include_directories(loflat_colmap_db PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(loflat_colmap_db PUBLIC loflat_camera_models loflat_common SQLite::SQLite3
                      ${OpenCV_LIBS})
loflat_add_test(loflat_colmap_db_tests
  SOURCES colmap_database_test.cc camera_models_test.cc exif_test.cc image_registration_test.cc
          sqlite_connection_test.cc database_schema_test.cc
  LIBS loflat_colmap_db)
# The SQL fixtures of each COLMAP release's schema.
target_compile_definitions(loflat_colmap_db_tests PRIVATE
                           LOFLAT_COLMAP_TESTDATA="${CMAKE_CURRENT_SOURCE_DIR}/testdata")

# --- matches to tracks (OpenCV + Eigen, no LibTorch) ---
add_library(loflat_tracks keypoint_merging.cc pair_selection.cc geometric_verification.cc)
target_include_directories(loflat_tracks PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(loflat_tracks PUBLIC ${OpenCV_LIBS} Eigen3::Eigen)
loflat_add_test(loflat_tracks_tests
  SOURCES keypoint_merging_test.cc pair_selection_test.cc geometric_verification_test.cc
  LIBS loflat_tracks loflat_common)

# --- loflat_colmap_match (LibTorch) ---
# The run itself needs no LibTorch: it sees the matcher through MatchingBackend/PairMatchSource.
add_library(loflat_colmap_matching
  colmap_match_run.cc
  colmap_matching.cc
  colmap_pair_verification.cc
  database_claim.cc
  match_preflight.cc
  match_side_tables.cc
)
target_link_libraries(loflat_colmap_matching PUBLIC loflat_colmap_db loflat_tracks loflat_common)

add_library(loflat_match_source loflat_match_source.cc)
target_link_libraries(loflat_match_source PUBLIC loflat_inference loflat_tracks)
target_precompile_headers(loflat_match_source REUSE_FROM loflat_kernels)

# Sharded matching: plan, shard results and merge (no LibTorch).
add_library(loflat_sharded_matching
  atomic_file.cc content_digest.cc match_plan.cc planned_options.cc shard_merge.cc
  shard_results.cc sharded_match_run.cc)
target_link_libraries(loflat_sharded_matching PUBLIC loflat_colmap_matching)
loflat_add_test(loflat_sharded_matching_tests
  SOURCES match_plan_test.cc shard_results_test.cc shard_merge_test.cc planned_options_test.cc
  LIBS loflat_sharded_matching)

loflat_tool(loflat_colmap_match TORCH LIBS loflat_colmap_matching loflat_sharded_matching
            loflat_match_source)

loflat_add_test(loflat_colmap_matching_tests
  SOURCES
    colmap_matching_test.cc
    colmap_pair_verification_test.cc
    database_claim_test.cc
    match_preflight_test.cc
    match_side_tables_test.cc
  LIBS loflat_colmap_matching)

# Command-line behaviour: bad input named, non-zero exit, existing files untouched.
if(LOFLAT_BUILD_TESTS)
  add_test(NAME cli.colmap_match_bad_input
           COMMAND bash ${PROJECT_SOURCE_DIR}/tests/colmap_match_cli.sh
                   $<TARGET_FILE:loflat_colmap_match> ${CMAKE_CURRENT_BINARY_DIR}/cli_work)
endif()

# End to end with the shipped weights and the real colmap mapper (skipped without weights).
# The fountain-P11 run is long: LOFLAT_LONG_TESTS=1 ctest --test-dir build -R mapper.fountain
if(LOFLAT_BUILD_TESTS)
  foreach(scene synthetic fountain)
    add_test(NAME mapper.${scene}_scene_registers_every_image
             COMMAND bash ${PROJECT_SOURCE_DIR}/tests/colmap_match_mapper.sh ${scene}
                     ${PROJECT_BINARY_DIR} ${CMAKE_CURRENT_BINARY_DIR}/mapper_${scene}
                     ${LOFLAT_SHARED_DIR})
    set_tests_properties(mapper.${scene}_scene_registers_every_image PROPERTIES
                         SKIP_RETURN_CODE 77 TIMEOUT 3600)
  endforeach()
endif()
