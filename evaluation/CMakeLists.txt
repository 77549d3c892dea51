# evaluation/: measuring matchers: ground-truth cameras of the dev scenes, two-view pose
# estimation and its metrics, the MegaDepth-1500 pairs, the pair benchmarks of loflat_eval_pairs
# (their matchers, evaluation loop and report) and the SIFT baseline.

# --- ground truth and pose metrics (neither Ceres nor LibTorch) ---
find_package(Ceres REQUIRED)
add_library(loflat_scene_gt
  pose_metrics.cc
  scene_cameras.cc
  turned_views.cc
)
target_include_directories(loflat_scene_gt PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(loflat_scene_gt PUBLIC opencv_core opencv_imgcodecs Eigen3::Eigen)

# Sampson refinement of two-view poses (Ceres, no LibTorch) for loflat_eval_pairs' magsac
# estimator; loflat_evaluation links it, so its binaries link OpenBLAS first.
add_library(loflat_pose_refinement relative_pose_refinement.cc)
target_include_directories(loflat_pose_refinement PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(loflat_pose_refinement PUBLIC loflat_scene_gt Eigen3::Eigen
                      PRIVATE Ceres::ceres)


# --- pair benchmarks (LibTorch) ---
add_library(loflat_evaluation
  bench_matchers.cc
  depth_check.cc
  evaluation_report.cc
  megadepth_pairs.cc
  pair_benchmark.cc
  pair_evaluation.cc
  pose_estimation.cc
  sift_matcher.cc
)
target_include_directories(loflat_evaluation PUBLIC ${PROJECT_SOURCE_DIR})
# loflat_pose_refinement (Ceres) is a separate torch-free library; what links this one links
# OpenBLAS first.
# Depth maps of MegaDepth scenes are HDF5: OpenCV's contrib module (libopencv-dev on Debian).
if(NOT TARGET opencv_hdf)
  message(FATAL_ERROR "OpenCV's hdf module (opencv_hdf) is needed to read MegaDepth depth maps")
endif()
target_link_libraries(loflat_evaluation PUBLIC loflat_inference loflat_scene_gt loflat_common
                      ${OpenCV_LIBS} Eigen3::Eigen nlohmann_json::nlohmann_json
                      PRIVATE loflat_pose_refinement opencv_hdf)
target_precompile_headers(loflat_evaluation REUSE_FROM loflat_kernels)

loflat_tool(loflat_eval_pairs TORCH LIBS loflat_evaluation loflat_pose_refinement)
loflat_tool(loflat_turn_images LIBS loflat_scene_gt opencv_imgcodecs)

loflat_add_test(loflat_evaluation_tests TORCH
  SOURCES
    bench_matchers_test.cc
    depth_check_test.cc
    evaluation_report_test.cc
    megadepth_pairs_test.cc
    pair_benchmark_test.cc
    pair_evaluation_test.cc
    pose_estimation_test.cc
    pose_metrics_test.cc
    relative_pose_refinement_test.cc
    scene_cameras_test.cc
    sift_matcher_test.cc
    turned_views_test.cc
  LIBS loflat_evaluation loflat_pose_refinement loflat_synthetic
  DISCOVERY_TIMEOUT 120
  ENVIRONMENT OMP_NUM_THREADS=2)

# Command-line behaviour: exit code 2 for usage errors, 1 for bad input, each with a message.
if(LOFLAT_BUILD_TESTS)
  set(EVAL $<TARGET_FILE:loflat_eval_pairs>)
  set(NOWHERE ${CMAKE_CURRENT_BINARY_DIR}/no_such_dir)
  loflat_cli_test(eval_pairs_help 0 "usage: loflat_eval_pairs" ${EVAL} --help)
  loflat_cli_test(eval_pairs_no_input 2 "exactly one of --scene, --homography and --megadepth"
                       ${EVAL})
  loflat_cli_test(eval_pairs_bad_matcher 2 "--matcher must be loflat, sift or both" ${EVAL}
                       --homography ${NOWHERE} --matcher orb)
  loflat_cli_test(eval_pairs_bad_scene 2 "--scene must be strecha" ${EVAL} --scene colmap:x)
  loflat_cli_test(eval_pairs_bad_rgbd_intrinsics 2 "--scene rgbd needs rgbd:DIR:FX,FY,CX,CY"
                       ${EVAL} --scene rgbd:${NOWHERE}:518,519,325.5)
  loflat_cli_test(eval_pairs_missing_bundler_images 1 "image folder '.*no_such_dir/images' does not exist"
                       ${EVAL} --scene bundler:${NOWHERE}/images:${NOWHERE}/bundle.out --matcher sift)
  loflat_cli_test(eval_pairs_missing_rgbd_poses 1 "cannot open '.*no_such_dir/pose.txt'" ${EVAL}
                       --scene rgbd:${NOWHERE}:518,519,325.5,253.5 --matcher sift)
  loflat_cli_test(eval_pairs_missing_gt 1 "no_such_dir/gt' does not exist" ${EVAL}
                       --scene strecha:${NOWHERE}/images:${NOWHERE}/gt --matcher sift)
  loflat_cli_test(eval_pairs_missing_homography 1 "no_such_dir' does not exist" ${EVAL}
                       --homography ${NOWHERE} --matcher sift)
  loflat_cli_test(eval_pairs_megadepth_no_root 2 "--megadepth needs --root" ${EVAL}
                       --megadepth ${NOWHERE}/pairs.tsv)
  loflat_cli_test(eval_pairs_megadepth_missing_tsv 1
                       "cannot open MegaDepth pair list '.*no_such_dir/pairs.tsv'" ${EVAL}
                       --megadepth ${NOWHERE}/pairs.tsv --root ${CMAKE_CURRENT_SOURCE_DIR}
                       --matcher sift)
  loflat_cli_test(eval_pairs_megadepth_missing_root 1 "MegaDepth root '.*no_such_dir' is not"
                       ${EVAL} --megadepth ${NOWHERE}/pairs.tsv --root ${NOWHERE} --matcher sift)
  set(MEGADEPTH_PAIRS ${LOFLAT_SHARED_DIR}/data/megadepth1500/pairs.tsv)
  if(EXISTS ${MEGADEPTH_PAIRS})
    loflat_cli_test(eval_pairs_megadepth_missing_images 1
                         "806 of the 806 images of .* are missing under the MegaDepth root .*. the first is '.*/Undistorted_SfM/0022/images/427154679_de14c315f4_o.jpg' \\(line 2\\)"
                         ${EVAL} --megadepth ${MEGADEPTH_PAIRS} --root ${CMAKE_CURRENT_SOURCE_DIR}
                         --matcher sift)
  endif()
  loflat_cli_test(eval_pairs_bad_estimator 2 "--estimator must be opencv, magsac or both"
                       ${EVAL} --scene strecha:${NOWHERE}/images:${NOWHERE}/gt --estimator ransac)
  loflat_cli_test(eval_pairs_homography_estimator 2 "--estimator is for relative pose" ${EVAL}
                       --homography ${NOWHERE} --estimator magsac)
endif()

