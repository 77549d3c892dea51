# training/: supervision from exact geometry, the training datasets, losses and the training loop.
add_library(loflat_training
  confidence_separation.cc
  depth_geometry.cc
  homography_dataset.cc
  losses.cc
  photo_split.cc
  scene_dataset.cc
  supervision.cc
  trainer.cc
)
target_link_libraries(loflat_training PUBLIC loflat_inference loflat_synthetic loflat_common)
target_precompile_headers(loflat_training REUSE_FROM loflat_kernels)

# Plotting needs OpenCV only.
add_library(loflat_training_plot training_plot.cc)
target_include_directories(loflat_training_plot PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(loflat_training_plot PUBLIC ${OpenCV_LIBS})

loflat_tool(loflat_train TORCH LIBS loflat_training)
loflat_tool(loflat_training_examples TORCH LIBS loflat_training)
loflat_tool(loflat_plot_training LIBS loflat_training_plot)

loflat_add_test(loflat_training_tests TORCH
  SOURCES
    confidence_separation_test.cc
    depth_geometry_test.cc
    losses_test.cc
    photo_split_test.cc
    supervision_test.cc
    trainer_test.cc
    training_plot_test.cc
  LIBS loflat_training loflat_training_plot
  DISCOVERY_TIMEOUT 120)
