# model/: the LoFLAT network as LibTorch modules (ResNet-FPN, position encoding, focused linear
# attention, coarse and fine transformers and matching); io/ reads and writes its weights.
add_library(loflat_model
  attention.cc
  coarse_matching.cc
  encoder_layer.cc
  feature_transformer.cc
  fine_matching.cc
  fine_preprocess.cc
  loflat_model.cc
  model_config.cc
  position_encoding.cc
  resnet_fpn.cc
  io/model_loading.cc
  io/safetensors.cc
  io/weights_io.cc
)
target_link_libraries(loflat_model PUBLIC loflat_kernels loflat_common nlohmann_json::nlohmann_json)
# Only model_loading.cc needs it; a target-wide definition would invalidate the shared PCH.
set_source_files_properties(io/model_loading.cc PROPERTIES
                            COMPILE_DEFINITIONS LOFLAT_SOURCE_MODELS_DIR="${PROJECT_SOURCE_DIR}/models")
target_precompile_headers(loflat_model REUSE_FROM loflat_kernels)

loflat_tool(loflat_export_weights TORCH LIBS loflat_model)

loflat_add_test(loflat_model_tests TORCH
  SOURCES
    attention_test.cc
    coarse_matching_test.cc
    fine_matching_test.cc
    loflat_model_test.cc
    model_config_test.cc
    position_encoding_test.cc
    resnet_fpn_test.cc
    io/weights_io_test.cc
  LIBS loflat_inference loflat_synthetic
  DISCOVERY_TIMEOUT 120
  ENVIRONMENT OMP_NUM_THREADS=2)
