# reconstruction/: ground-truth scenes, two-view geometry, the SIFT reference matcher and the
# pair benchmarks (loflat_eval_pairs).
add_library(loflat_reconstruction
  depth_check.cc
  megadepth_pairs.cc
  pair_benchmark.cc
  pose_estimation.cc
  sift_matcher.cc
)
target_include_directories(loflat_reconstruction PUBLIC ${PROJECT_SOURCE_DIR})
# loflat_pose_refinement (Ceres) is a separate torch-free library; what links this one links
# OpenBLAS first.
# Depth maps of MegaDepth scenes are HDF5: OpenCV's contrib module (libopencv-dev on Debian).
if(NOT TARGET opencv_hdf)
  message(FATAL_ERROR "OpenCV's hdf module (opencv_hdf) is needed to read MegaDepth depth maps")
endif()
target_link_libraries(loflat_reconstruction PUBLIC loflat_matcher loflat_scene_gt ${OpenCV_LIBS}
                      Eigen3::Eigen PRIVATE loflat_pose_refinement opencv_hdf)
target_precompile_headers(loflat_reconstruction REUSE_FROM loflat_matcher)

add_executable(loflat_eval_pairs tools/loflat_eval_pairs.cc)
target_link_libraries(loflat_eval_pairs PRIVATE loflat_reconstruction loflat_pose_refinement
                      loflat_common)
loflat_link_openblas_first(loflat_eval_pairs)
target_precompile_headers(loflat_eval_pairs REUSE_FROM loflat_matcher)
install(TARGETS loflat_eval_pairs RUNTIME DESTINATION bin)

if(LOFLAT_BUILD_TESTS)
  add_executable(loflat_reconstruction_tests
    feature_cache_test.cc
    depth_check_test.cc
    megadepth_pairs_test.cc
    pair_benchmark_test.cc
    pose_estimation_test.cc
    pose_metrics_test.cc
    scene_cameras_test.cc
    sift_matcher_test.cc
  )
  target_link_libraries(loflat_reconstruction_tests PRIVATE loflat_reconstruction
                        loflat_synthetic GTest::gtest GTest::gtest_main)
  target_compile_definitions(loflat_reconstruction_tests PRIVATE
                             LOFLAT_SHARED_DIR_DEFAULT="${LOFLAT_SHARED_DIR}")
  loflat_link_openblas_first(loflat_reconstruction_tests)
  target_precompile_headers(loflat_reconstruction_tests REUSE_FROM loflat_matcher_tests)
  gtest_discover_tests(loflat_reconstruction_tests DISCOVERY_TIMEOUT 120
                       PROPERTIES ENVIRONMENT "OMP_NUM_THREADS=2")
endif()

# Command-line behaviour: exit code 2 for usage errors, 1 for bad input, each with a message.
if(LOFLAT_BUILD_TESTS)
  set(EVAL $<TARGET_FILE:loflat_eval_pairs>)
  set(NOWHERE ${CMAKE_CURRENT_BINARY_DIR}/no_such_dir)
  function(loflat_eval_cli_test name code regex)
    add_test(NAME cli.${name}
             COMMAND bash ${PROJECT_SOURCE_DIR}/tests/expect_exit.sh ${code} ${regex} ${ARGN})
  endfunction()
  loflat_eval_cli_test(eval_pairs_help 0 "usage: loflat_eval_pairs" ${EVAL} --help)
  loflat_eval_cli_test(eval_pairs_no_input 2 "exactly one of --scene, --homography and --megadepth"
                       ${EVAL})
  loflat_eval_cli_test(eval_pairs_bad_matcher 2 "--matcher must be loflat, sift or both" ${EVAL}
                       --homography ${NOWHERE} --matcher orb)
  loflat_eval_cli_test(eval_pairs_bad_scene 2 "--scene must be strecha" ${EVAL} --scene colmap:x)
  loflat_eval_cli_test(eval_pairs_bad_rgbd_intrinsics 2 "--scene rgbd needs rgbd:DIR:FX,FY,CX,CY"
                       ${EVAL} --scene rgbd:${NOWHERE}:518,519,325.5)
  loflat_eval_cli_test(eval_pairs_missing_bundler_images 1 "image folder '.*no_such_dir/images' does not exist"
                       ${EVAL} --scene bundler:${NOWHERE}/images:${NOWHERE}/bundle.out --matcher sift)
  loflat_eval_cli_test(eval_pairs_missing_rgbd_poses 1 "cannot open '.*no_such_dir/pose.txt'" ${EVAL}
                       --scene rgbd:${NOWHERE}:518,519,325.5,253.5 --matcher sift)
  loflat_eval_cli_test(eval_pairs_missing_gt 1 "no_such_dir/gt' does not exist" ${EVAL}
                       --scene strecha:${NOWHERE}/images:${NOWHERE}/gt --matcher sift)
  loflat_eval_cli_test(eval_pairs_missing_homography 1 "no_such_dir' does not exist" ${EVAL}
                       --homography ${NOWHERE} --matcher sift)
  loflat_eval_cli_test(eval_pairs_megadepth_no_root 2 "--megadepth needs --root" ${EVAL}
                       --megadepth ${NOWHERE}/pairs.tsv)
  loflat_eval_cli_test(eval_pairs_megadepth_missing_tsv 1
                       "cannot open MegaDepth pair list '.*no_such_dir/pairs.tsv'" ${EVAL}
                       --megadepth ${NOWHERE}/pairs.tsv --root ${CMAKE_CURRENT_SOURCE_DIR}
                       --matcher sift)
  loflat_eval_cli_test(eval_pairs_megadepth_missing_root 1 "MegaDepth root '.*no_such_dir' is not"
                       ${EVAL} --megadepth ${NOWHERE}/pairs.tsv --root ${NOWHERE} --matcher sift)
  set(MEGADEPTH_PAIRS ${LOFLAT_SHARED_DIR}/data/megadepth1500/pairs.tsv)
  if(EXISTS ${MEGADEPTH_PAIRS})
    loflat_eval_cli_test(eval_pairs_megadepth_missing_images 1
                         "806 of the 806 images of .* are missing under the MegaDepth root .*. the first is '.*/Undistorted_SfM/0022/images/427154679_de14c315f4_o.jpg' \\(line 2\\)"
                         ${EVAL} --megadepth ${MEGADEPTH_PAIRS} --root ${CMAKE_CURRENT_SOURCE_DIR}
                         --matcher sift)
  endif()
  loflat_eval_cli_test(eval_pairs_bad_estimator 2 "--estimator must be opencv, magsac or both"
                       ${EVAL} --scene strecha:${NOWHERE}/images:${NOWHERE}/gt --estimator ransac)
  loflat_eval_cli_test(eval_pairs_homography_estimator 2 "--estimator is for relative pose" ${EVAL}
                       --homography ${NOWHERE} --estimator magsac)
endif()

# --- models and scoring (no LibTorch) ---
# Reading, writing and scoring COLMAP models. Ceres links ATLAS's BLAS on Debian, so nothing here
# links LibTorch; the GT cameras and pose metrics live in loflat_scene_gt (neither Ceres nor
# LibTorch), which loflat_reconstruction shares.
find_package(Ceres REQUIRED)
add_library(loflat_scene_gt
  pose_metrics.cc
  scene_cameras.cc
)
target_include_directories(loflat_scene_gt PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(loflat_scene_gt PUBLIC opencv_core Eigen3::Eigen)

add_library(loflat_models
  colmap_model.cc
  model_evaluation.cc
  model_statistics.cc
  sim3_alignment.cc
)
target_include_directories(loflat_models PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(loflat_models PUBLIC loflat_scene_gt loflat_camera_models Eigen3::Eigen PRIVATE Ceres::ceres)

# Sampson refinement of two-view poses (Ceres, no LibTorch) for loflat_eval_pairs' magsac
# estimator; loflat_reconstruction links it, so its binaries link OpenBLAS first.
add_library(loflat_pose_refinement relative_pose_refinement.cc)
target_include_directories(loflat_pose_refinement PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(loflat_pose_refinement PUBLIC loflat_scene_gt Eigen3::Eigen
                      PRIVATE Ceres::ceres)

if(LOFLAT_BUILD_TESTS)
  add_executable(loflat_models_tests
    colmap_model_test.cc
    model_evaluation_test.cc
    model_statistics_test.cc
    relative_pose_refinement_test.cc
    sim3_alignment_test.cc
  )
  target_link_libraries(loflat_models_tests PRIVATE loflat_models loflat_pose_refinement
                        opencv_calib3d
                        GTest::gtest GTest::gtest_main)
  target_compile_definitions(loflat_models_tests PRIVATE
                             LOFLAT_SHARED_DIR_DEFAULT="${LOFLAT_SHARED_DIR}")
  gtest_discover_tests(loflat_models_tests DISCOVERY_TIMEOUT 60)
endif()

# --- loflat_reconstruct (no LibTorch) ---
# Photos to a scored model: drives colmap and the matcher tool as processes (loflat_colmap_match
# links LibTorch, this links Ceres), writes report.json/.md and the PNG plots.
find_package(SQLite3 REQUIRED)
add_library(loflat_pipeline
  colmap_pipeline.cc
  reconstruction_report.cc
  report_plots.cc
  track_refinement.cc
)
target_include_directories(loflat_pipeline PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(loflat_pipeline PUBLIC loflat_models loflat_common
                      nlohmann_json::nlohmann_json ${OpenCV_LIBS} PRIVATE loflat_colmap_db
                      SQLite::SQLite3 Threads::Threads)

add_executable(loflat_reconstruct tools/loflat_reconstruct.cc)
target_link_libraries(loflat_reconstruct PRIVATE loflat_pipeline loflat_common)
install(TARGETS loflat_reconstruct RUNTIME DESTINATION bin)

if(LOFLAT_BUILD_TESTS)
  add_executable(loflat_pipeline_tests
    colmap_pipeline_test.cc
    reconstruction_report_test.cc
    track_refinement_test.cc
  )
  target_link_libraries(loflat_pipeline_tests PRIVATE loflat_pipeline loflat_colmap_db
                        SQLite::SQLite3 GTest::gtest GTest::gtest_main)
  # The SIFT pipeline test renders its scene with the (OpenCV-only) scene renderer.
  add_dependencies(loflat_pipeline_tests loflat_render_scene)
  target_compile_definitions(loflat_pipeline_tests PRIVATE
                             LOFLAT_SHARED_DIR_DEFAULT="${LOFLAT_SHARED_DIR}"
                             LOFLAT_RENDER_SCENE="$<TARGET_FILE:loflat_render_scene>")
  gtest_discover_tests(loflat_pipeline_tests DISCOVERY_TIMEOUT 60)

  set(RECONSTRUCT $<TARGET_FILE:loflat_reconstruct>)
  set(NOWHERE ${CMAKE_CURRENT_BINARY_DIR}/no_such_dir)
  set(RECON_WS ${CMAKE_CURRENT_BINARY_DIR}/reconstruct_cli)
  function(loflat_reconstruct_cli_test name code regex)
    add_test(NAME cli.${name}
             COMMAND bash ${PROJECT_SOURCE_DIR}/tests/expect_exit.sh ${code} ${regex} ${ARGN})
  endfunction()
  loflat_reconstruct_cli_test(reconstruct_help 0 "usage: loflat_reconstruct" ${RECONSTRUCT} --help)
  loflat_reconstruct_cli_test(reconstruct_no_workspace 2 "--workspace is required"
                              ${RECONSTRUCT} --image_path ${NOWHERE})
  loflat_reconstruct_cli_test(reconstruct_no_input 2 "exactly one of --image_path DIR and --demo"
                              ${RECONSTRUCT} --workspace ${RECON_WS})
  loflat_reconstruct_cli_test(reconstruct_bad_matcher 2 "--matcher must be loflat, sift or both"
                              ${RECONSTRUCT} --image_path ${NOWHERE} --workspace ${RECON_WS}
                              --matcher orb)
  loflat_reconstruct_cli_test(reconstruct_bad_gt 2 "--gt must be strecha:GT_DIR" ${RECONSTRUCT}
                              --image_path ${NOWHERE} --workspace ${RECON_WS} --gt bundler:x)
  loflat_reconstruct_cli_test(reconstruct_bad_camera_model 2 "--camera_model" ${RECONSTRUCT}
                              --image_path ${NOWHERE} --workspace ${RECON_WS}
                              --camera_model FISHEYE_X)
  loflat_reconstruct_cli_test(reconstruct_sift_retrieval 2 "has no SIFT equivalent"
                              ${RECONSTRUCT} --image_path ${NOWHERE} --workspace ${RECON_WS}
                              --matcher sift --pairs retrieval:5)
  loflat_reconstruct_cli_test(reconstruct_refine_sift 2 "--refine refines the loflat model"
                              ${RECONSTRUCT} --image_path ${NOWHERE} --workspace ${RECON_WS}
                              --matcher sift --refine)
  loflat_reconstruct_cli_test(reconstruct_refine_option_alone 2 "options need --refine"
                              ${RECONSTRUCT} --image_path ${NOWHERE} --workspace ${RECON_WS}
                              --refine_min_ncc 0.5)
  loflat_reconstruct_cli_test(reconstruct_missing_images 1 "image folder '.*no_such_dir' does not exist"
                              ${RECONSTRUCT} --image_path ${NOWHERE} --workspace ${RECON_WS})
  loflat_reconstruct_cli_test(reconstruct_missing_colmap 1 "colmap not found" ${RECONSTRUCT}
                              --image_path ${CMAKE_CURRENT_SOURCE_DIR} --workspace ${RECON_WS}
                              --matcher sift --colmap ${NOWHERE}/colmap)
  loflat_reconstruct_cli_test(reconstruct_missing_match_tool 1 "--match_tool .* is not an executable"
                              ${RECONSTRUCT} --image_path ${CMAKE_CURRENT_SOURCE_DIR}
                              --workspace ${RECON_WS} --match_tool ${NOWHERE}/loflat_colmap_match)
  loflat_reconstruct_cli_test(reconstruct_missing_weights 1 "weights file .* does not exist"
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
