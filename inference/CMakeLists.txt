# inference/: matching a pair fast: image preprocessing, the folded inference network, streamed
# coarse matching, match refinement and pictures, threads, memory and profiling.
add_library(loflat_inference
  anchor_lattice.cc
  coarse_matching_streamed.cc
  cpu_allocator.cc
  flops.cc
  image_preprocess.cc
  inference_optimization.cc
  match_refinement.cc
  match_visualization.cc
  matching_network.cc
  measured_peaks.cc
  op_profile.cc
  pair_matcher.cc
  precision_agreement.cc
  stage_benchmark.cc
  threads.cc
  turn_search.cc
)
target_link_libraries(loflat_inference PUBLIC loflat_model ${OpenCV_LIBS} Threads::Threads
                      ${CMAKE_DL_LIBS})
target_precompile_headers(loflat_inference REUSE_FROM loflat_kernels)

loflat_tool(loflat_match TORCH LIBS loflat_inference)
loflat_tool(loflat_bench TORCH LIBS loflat_inference)

loflat_add_test(loflat_inference_tests TORCH
  SOURCES
    anchor_lattice_test.cc
    coarse_matching_streamed_test.cc
    cpu_allocator_test.cc
    feature_cache_test.cc
    image_preprocess_test.cc
    inference_optimization_test.cc
    match_refinement_test.cc
    matching_network_test.cc
    measured_peaks_test.cc
    op_profile_test.cc
    precision_agreement_test.cc
    stage_benchmark_test.cc
    threads_test.cc
    turn_search_test.cc
  LIBS loflat_inference loflat_synthetic
  DISCOVERY_TIMEOUT 120
  ENVIRONMENT OMP_NUM_THREADS=2)
