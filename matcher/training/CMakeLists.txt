# matcher/training/: supervision, losses, data and the training loop.
add_library(loflat_training confidence_separation.cc depth_geometry.cc homography_dataset.cc losses.cc
            photo_split.cc
            scene_dataset.cc supervision.cc trainer.cc)
target_link_libraries(loflat_training PUBLIC loflat_matcher loflat_synthetic loflat_common)
target_precompile_headers(loflat_training REUSE_FROM loflat_matcher)

add_executable(loflat_train ${CMAKE_CURRENT_SOURCE_DIR}/../tools/loflat_train.cc)
target_link_libraries(loflat_train PRIVATE loflat_training loflat_common)
loflat_link_openblas_first(loflat_train)
target_precompile_headers(loflat_train REUSE_FROM loflat_matcher)
install(TARGETS loflat_train RUNTIME DESTINATION bin)

# Plotting needs OpenCV only.
add_library(loflat_training_plot training_plot.cc)
target_include_directories(loflat_training_plot PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(loflat_training_plot PUBLIC ${OpenCV_LIBS})
add_executable(loflat_plot_training ${CMAKE_CURRENT_SOURCE_DIR}/../tools/loflat_plot_training.cc)
target_link_libraries(loflat_plot_training PRIVATE loflat_training_plot loflat_common)
install(TARGETS loflat_plot_training RUNTIME DESTINATION bin)

if(LOFLAT_BUILD_TESTS)
  add_executable(loflat_training_tests confidence_separation_test.cc depth_geometry_test.cc
                 losses_test.cc photo_split_test.cc
                 supervision_test.cc
                 trainer_test.cc training_plot_test.cc)
  target_link_libraries(loflat_training_tests PRIVATE loflat_training loflat_training_plot GTest::gtest
                        GTest::gtest_main)
  loflat_link_openblas_first(loflat_training_tests)
  target_precompile_headers(loflat_training_tests REUSE_FROM loflat_matcher_tests)
  target_compile_definitions(loflat_training_tests PRIVATE
                             LOFLAT_SHARED_DIR_DEFAULT="${LOFLAT_SHARED_DIR}")
  gtest_discover_tests(loflat_training_tests DISCOVERY_TIMEOUT 120)
endif()

add_executable(loflat_training_examples
               ${CMAKE_CURRENT_SOURCE_DIR}/../tools/loflat_training_examples.cc)
target_link_libraries(loflat_training_examples PRIVATE loflat_training loflat_common)
loflat_link_openblas_first(loflat_training_examples)
target_precompile_headers(loflat_training_examples REUSE_FROM loflat_matcher)
install(TARGETS loflat_training_examples RUNTIME DESTINATION bin)
