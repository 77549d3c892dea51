# kernels/: hand-written CPU kernels of the network's hot loops (attention, normalisation, dual
# softmax, bf16 products), each with a portable path and AVX-512 variants in avx512/ picked at run
# time (dispatch.h, README.md).
add_library(loflat_kernels
  add_relu_kernel.cc
  bf16_conversion.cc
  bf16_narrowing.cc
  cpu_features.cc
  dual_softmax_kernel.cc
  elu_feature_map.cc
  elu_window_attention.cc
  fine_stage_kernel.cc
  focused_attention_kernel.cc
  focused_feature_map.cc
  layer_norm_kernel.cc
  layer_output_kernel.cc
  linear_attention_backward.cc
  linear_attention_forward.cc
  linear_attention_heads.cc
  linear_attention_inputs.cc
  matrix_product.cc
  avx512/bf16_narrowing_avx512.cc
  avx512/dual_softmax_kernel_avx512.cc
  avx512/elu_feature_map_avx512.cc
  avx512/focused_attention_kernel_avx512.cc
  avx512/layer_norm_kernel_avx512.cc
  avx512/linear_attention_heads_avx512.cc
)
target_include_directories(loflat_kernels PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(loflat_kernels PUBLIC ${TORCH_LIBRARIES} OpenMP::OpenMP_CXX
                      PRIVATE ${LOFLAT_DNNL})
# The precompiled LibTorch header every LibTorch target reuses.
target_precompile_headers(loflat_kernels PRIVATE <torch/torch.h>)

# Checked against plain LibTorch and the model's reference layers.
loflat_add_test(loflat_kernels_tests TORCH
  SOURCES
    add_relu_kernel_test.cc
    bf16_conversion_test.cc
    bf16_narrowing_test.cc
    dispatch_test.cc
    dual_softmax_kernel_test.cc
    fine_stage_kernel_test.cc
    focused_attention_kernel_test.cc
    focused_feature_map_test.cc
    layer_norm_kernel_test.cc
    layer_output_kernel_test.cc
    linear_attention_kernel_test.cc
    matrix_product_test.cc
  LIBS loflat_inference
  DISCOVERY_TIMEOUT 120
  ENVIRONMENT OMP_NUM_THREADS=2)
