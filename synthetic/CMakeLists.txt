# synthetic/: training and test pairs with exact geometry, rendered here (OpenCV only): procedural
# textures, homographic pairs, piecewise-planar courtyards, rooms, object rings and planes.
add_library(loflat_synthetic
  homography_pair.cc
  object_world.cc
  plane_world.cc
  procedural_texture.cc
  room_world.cc
  scene_rendering.cc
  world_textures.cc
)
target_include_directories(loflat_synthetic PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(loflat_synthetic PUBLIC ${OpenCV_LIBS})

loflat_tool(loflat_synth_pair LIBS loflat_synthetic)
loflat_tool(loflat_render_scene LIBS loflat_synthetic)

loflat_add_test(loflat_synthetic_tests
  SOURCES homography_pair_test.cc scene_rendering_test.cc synthetic_worlds_test.cc
  LIBS loflat_synthetic)
