# matcher/: the LoFLAT network, its weights, preprocessing and inference.
add_library(loflat_matcher
  add_relu_kernel.cc
  attention.cc
  bf16_conversion.cc
  bf16_narrowing.cc
  coarse_matching.cc
  coarse_matching_streamed.cc
  cpu_allocator.cc
  cpu_features.cc
  dual_softmax_kernel.cc
  dual_softmax_kernel_avx512.cc
  encoder_layer.cc
  feature_transformer.cc
  fine_matching.cc
  fine_preprocess.cc
  fine_stage_kernel.cc
  flops.cc
  focused_attention_kernel.cc
  image_preprocess.cc
  inference_optimization.cc
  layer_norm_kernel.cc
  layer_norm_kernel_avx512.cc
  layer_output_kernel.cc
  linear_attention_kernel.cc
  linear_attention_kernel_avx512.cc
  loflat_model.cc
  match_refinement.cc
  match_visualization.cc
  matrix_product.cc
  model_config.cc
  model_loading.cc
  op_profile.cc
  pair_matcher.cc
  position_encoding.cc
  resnet_fpn.cc
  safetensors.cc
  threads.cc
  weights_io.cc
)
target_include_directories(loflat_matcher PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(loflat_matcher PUBLIC loflat_common ${TORCH_LIBRARIES} ${OpenCV_LIBS}
                      nlohmann_json::nlohmann_json Threads::Threads OpenMP::OpenMP_CXX
                      ${CMAKE_DL_LIBS})
target_link_libraries(loflat_matcher PRIVATE ${LOFLAT_DNNL})
# Only model_loading.cc needs it; a target-wide definition would invalidate the shared PCH.
set_source_files_properties(model_loading.cc PROPERTIES
                            COMPILE_DEFINITIONS LOFLAT_SOURCE_MODELS_DIR="${PROJECT_SOURCE_DIR}/models")
target_precompile_headers(loflat_matcher PRIVATE <torch/torch.h>)

# Synthetic pairs: OpenCV only, no LibTorch.
add_library(loflat_synthetic procedural_texture.cc homography_pair.cc scene_rendering.cc
            world_textures.cc room_world.cc object_world.cc plane_world.cc)
target_include_directories(loflat_synthetic PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(loflat_synthetic PUBLIC ${OpenCV_LIBS})

function(loflat_tool name)
  add_executable(${name} tools/${name}.cc)
  target_link_libraries(${name} PRIVATE ${ARGN} loflat_common)
  install(TARGETS ${name} RUNTIME DESTINATION bin)
endfunction()

loflat_tool(loflat_match loflat_matcher)
loflat_tool(loflat_bench loflat_matcher)
loflat_tool(loflat_export_weights loflat_matcher)
loflat_tool(loflat_synth_pair loflat_synthetic)
loflat_tool(loflat_render_scene loflat_synthetic)
foreach(tool loflat_match loflat_bench loflat_export_weights)
  loflat_link_openblas_first(${tool})
  target_precompile_headers(${tool} REUSE_FROM loflat_matcher)
endforeach()

if(LOFLAT_BUILD_TESTS)
  add_executable(loflat_matcher_tests
    add_relu_kernel_test.cc
    attention_test.cc
    bf16_conversion_test.cc
    bf16_narrowing_test.cc
    coarse_matching_streamed_test.cc
    coarse_matching_test.cc
    cpu_allocator_test.cc
    dual_softmax_kernel_test.cc
    fine_matching_test.cc
    fine_stage_kernel_test.cc
    focused_attention_kernel_test.cc
    image_preprocess_test.cc
    inference_optimization_test.cc
    layer_norm_kernel_test.cc
    layer_output_kernel_test.cc
    linear_attention_kernel_test.cc
    loflat_model_test.cc
    match_refinement_test.cc
    matrix_product_test.cc
    model_config_test.cc
    op_profile_test.cc
    position_encoding_test.cc
    resnet_fpn_test.cc
    threads_test.cc
    weights_io_test.cc
  )
  target_link_libraries(loflat_matcher_tests PRIVATE loflat_matcher loflat_synthetic
                        GTest::gtest GTest::gtest_main)
  target_compile_definitions(loflat_matcher_tests PRIVATE
                             LOFLAT_SHARED_DIR_DEFAULT="${LOFLAT_SHARED_DIR}")
  loflat_link_openblas_first(loflat_matcher_tests)
  target_precompile_headers(loflat_matcher_tests PRIVATE <torch/torch.h> <gtest/gtest.h>)
  gtest_discover_tests(loflat_matcher_tests DISCOVERY_TIMEOUT 120
                       PROPERTIES ENVIRONMENT "OMP_NUM_THREADS=2")

  add_executable(loflat_synthetic_tests homography_pair_test.cc scene_rendering_test.cc
                 synthetic_worlds_test.cc)
  target_link_libraries(loflat_synthetic_tests PRIVATE loflat_synthetic GTest::gtest
                        GTest::gtest_main)
  gtest_discover_tests(loflat_synthetic_tests)
endif()

add_subdirectory(training)
