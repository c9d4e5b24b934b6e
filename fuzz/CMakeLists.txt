# libFuzzer targets (ZHSKIN_BUILD_FUZZ=ON, clang only; docs/robustness.md). Every
# fuzz/fuzz_*.cpp is one target linked with -fsanitize=fuzzer. They link one static library
# of just the reader sources (and what those call), compiled with -fsanitize=fuzzer-no-link
# plus ZHSKIN_SANITIZE (address,undefined in the fuzz preset): the shading, bake, fit and
# eval code is not built here.
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "ZHSKIN_BUILD_FUZZ needs clang (-DCMAKE_CXX_COMPILER=clang++)")
endif()
set(ZHSKIN_FUZZ_READER_SOURCES
  src/runtime/animation.cpp src/runtime/brdf.cpp src/runtime/brdf_kernel.cpp src/runtime/brdf_phong.cpp
  src/runtime/brdf_table_io.cpp src/runtime/character.cpp src/runtime/pose_features.cpp
  src/runtime/character_io.cpp src/runtime/image.cpp src/runtime/io.cpp src/runtime/output_file.cpp src/runtime/lighting.cpp
  src/runtime/model.cpp src/runtime/pose_code.cpp src/runtime/sh.cpp src/runtime/sh_axes.cpp src/runtime/zh.cpp
  src/offline/bake_file.cpp src/offline/bake_augment_spec.cpp src/offline/bake_checkpoint.cpp src/offline/holdout.cpp
  src/offline/import.cpp src/offline/import_weld.cpp src/offline/import_isolated.cpp)
list(TRANSFORM ZHSKIN_FUZZ_READER_SOURCES PREPEND ${PROJECT_SOURCE_DIR}/)
add_library(zhskin_fuzz_readers STATIC ${ZHSKIN_FUZZ_READER_SOURCES})
target_include_directories(zhskin_fuzz_readers PUBLIC ${PROJECT_SOURCE_DIR}/include)
target_compile_definitions(zhskin_fuzz_readers PUBLIC EIGEN_MAX_STATIC_ALIGN_BYTES=16)
target_link_libraries(zhskin_fuzz_readers PUBLIC Eigen3::Eigen TBB::tbb OpenEXR::OpenEXR PkgConfig::STB assimp::assimp)

file(GLOB ZHSKIN_FUZZ_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/fuzz_*.cpp)
add_custom_target(fuzz_targets)
foreach(src ${ZHSKIN_FUZZ_SOURCES})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE zhskin_fuzz_readers)
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  add_dependencies(fuzz_targets ${name})
endforeach()
