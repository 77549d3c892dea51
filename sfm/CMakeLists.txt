# sfm/: reconstructions: COLMAP models, their scoring against ground truth (Sim3 alignment), the
# loflat_reconstruct pipeline that drives colmap and the matcher, track refinement and reports.
find_package(Ceres REQUIRED)
find_package(SQLite3 REQUIRED)

# --- models and scoring (no LibTorch: Ceres links ATLAS's BLAS on Debian) ---
add_library(loflat_models
  colmap_model.cc
  model_evaluation.cc
  model_statistics.cc
  sim3_alignment.cc
)
target_include_directories(loflat_models PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(loflat_models PUBLIC loflat_scene_gt loflat_camera_models loflat_common
                      Eigen3::Eigen PRIVATE Ceres::ceres)

# Photos to a scored model: drives colmap and the matcher tool as processes (loflat_colmap_match
# links LibTorch, this links Ceres), writes report.json/.md and the PNG plots.
add_library(loflat_pipeline
  camera_removal.cc
  camera_support.cc
  colmap_commands.cc
  database_counts.cc
  ground_truth_spec.cc
  model_refinement.cc
  reconstruction_pipeline.cc
  reconstruction_report.cc
  reconstruction_run.cc
  report_plots.cc
  step_runner.cc
  tool_discovery.cc
  track_refinement.cc
)
target_include_directories(loflat_pipeline PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(loflat_pipeline PUBLIC loflat_models loflat_common
                      nlohmann_json::nlohmann_json ${OpenCV_LIBS} PRIVATE loflat_colmap_db
                      Threads::Threads)

loflat_tool(loflat_reconstruct LIBS loflat_pipeline)

loflat_add_test(loflat_sfm_tests
  SOURCES
    camera_removal_test.cc
    camera_support_test.cc
    colmap_commands_test.cc
    colmap_model_test.cc
    database_counts_test.cc
    ground_truth_spec_test.cc
    model_evaluation_test.cc
    model_refinement_test.cc
    model_statistics_test.cc
    reconstruction_pipeline_test.cc
    reconstruction_report_test.cc
    reconstruction_run_test.cc
    sim3_alignment_test.cc
    step_runner_test.cc
    tool_discovery_test.cc
    track_refinement_test.cc
  LIBS loflat_pipeline loflat_colmap_db SQLite::SQLite3 opencv_calib3d)
if(LOFLAT_BUILD_TESTS)
  # The SIFT pipeline test renders its scene with the (OpenCV-only) scene renderer.
  add_dependencies(loflat_sfm_tests loflat_render_scene)
  target_compile_definitions(loflat_sfm_tests PRIVATE
                             LOFLAT_RENDER_SCENE="$<TARGET_FILE:loflat_render_scene>")

  set(RECONSTRUCT $<TARGET_FILE:loflat_reconstruct>)
  set(NOWHERE ${CMAKE_CURRENT_BINARY_DIR}/no_such_dir)
  set(RECON_WS ${CMAKE_CURRENT_BINARY_DIR}/reconstruct_cli)
  loflat_cli_test(reconstruct_help 0 "usage: loflat_reconstruct" ${RECONSTRUCT} --help)
  loflat_cli_test(reconstruct_no_workspace 2 "--workspace is required"
                              ${RECONSTRUCT} --image_path ${NOWHERE})
  loflat_cli_test(reconstruct_no_input 2 "exactly one of --image_path DIR and --demo"
                              ${RECONSTRUCT} --workspace ${RECON_WS})
  loflat_cli_test(reconstruct_bad_matcher 2 "--matcher must be loflat, sift or both"
                              ${RECONSTRUCT} --image_path ${NOWHERE} --workspace ${RECON_WS}
                              --matcher orb)
  loflat_cli_test(reconstruct_bad_gt 2 "--gt must be strecha:GT_DIR" ${RECONSTRUCT}
                              --image_path ${NOWHERE} --workspace ${RECON_WS} --gt bogus:x)
  loflat_cli_test(reconstruct_bad_camera_model 2 "--camera_model" ${RECONSTRUCT}
                              --image_path ${NOWHERE} --workspace ${RECON_WS}
                              --camera_model FISHEYE_X)
  loflat_cli_test(reconstruct_sift_retrieval 2 "has no SIFT equivalent"
                              ${RECONSTRUCT} --image_path ${NOWHERE} --workspace ${RECON_WS}
                              --matcher sift --pairs retrieval:5)
  loflat_cli_test(reconstruct_refine_sift 2 "--refine refines the loflat model"
                              ${RECONSTRUCT} --image_path ${NOWHERE} --workspace ${RECON_WS}
                              --matcher sift --refine)
  loflat_cli_test(reconstruct_refine_option_alone 2 "options need --refine"
                              ${RECONSTRUCT} --image_path ${NOWHERE} --workspace ${RECON_WS}
                              --refine_min_ncc 0.5)
  loflat_cli_test(reconstruct_missing_images 1 "image folder '.*no_such_dir' does not exist"
                              ${RECONSTRUCT} --image_path ${NOWHERE} --workspace ${RECON_WS})
  loflat_cli_test(reconstruct_missing_colmap 1 "colmap not found" ${RECONSTRUCT}
                              --image_path ${CMAKE_CURRENT_SOURCE_DIR} --workspace ${RECON_WS}
                              --matcher sift --colmap ${NOWHERE}/colmap)
  loflat_cli_test(reconstruct_missing_match_tool 1 "--match_tool .* is not an executable"
                              ${RECONSTRUCT} --image_path ${CMAKE_CURRENT_SOURCE_DIR}
                              --workspace ${RECON_WS} --match_tool ${NOWHERE}/loflat_colmap_match)
  loflat_cli_test(reconstruct_missing_weights 1 "weights file .* does not exist"
                              ${RECONSTRUCT} --image_path ${CMAKE_CURRENT_SOURCE_DIR}
                              --workspace ${RECON_WS} --match_tool /bin/true
                              --weights ${NOWHERE}/w.safetensors)
  # LoFLAT end to end on 4 small rendered views (random weights: it must report, not crash).
  add_test(NAME cli.reconstruct_loflat_small_scene
           COMMAND bash ${PROJECT_SOURCE_DIR}/tests/reconstruct_demo.sh ${RECONSTRUCT}
                   $<TARGET_FILE:loflat_render_scene> $<TARGET_FILE:loflat_colmap_match>
                   ${CMAKE_CURRENT_BINARY_DIR}/reconstruct_demo)
  set_tests_properties(cli.reconstruct_loflat_small_scene PROPERTIES SKIP_RETURN_CODE 77
                       TIMEOUT 600)
endif()
