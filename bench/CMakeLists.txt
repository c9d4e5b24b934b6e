# Google Benchmark micro-benchmarks: every bench/*_bench.cpp goes into zhskin_microbench.
find_package(benchmark REQUIRED)
file(GLOB srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_bench.cpp)
if(NOT TARGET zhskin_gl)
  list(FILTER srcs EXCLUDE REGEX "gpu_bench\\.cpp$")  # needs the OpenGL library
endif()
if(srcs)
  add_executable(zhskin_microbench ${srcs})
  target_link_libraries(zhskin_microbench PRIVATE zhskin_runtime benchmark::benchmark benchmark::benchmark_main)
  if(TARGET zhskin_offline)
    target_link_libraries(zhskin_microbench PRIVATE zhskin_offline)
    # bake_bench.cpp plugs other tracing schemes into the bake kernel's pieces (bake_kernel.hpp).
    target_include_directories(zhskin_microbench PRIVATE ${PROJECT_SOURCE_DIR}/src/offline)
  endif()
  if(TARGET zhskin_gl)
    target_link_libraries(zhskin_microbench PRIVATE zhskin_gl)
  endif()
endif()

# Issue 9's piecewise-linear experiment (docs/generalisation.md): an offline measurement, not a benchmark.
if(TARGET zhskin_offline)
  add_executable(zhskin_piecewise_experiment piecewise_experiment.cpp)
  target_link_libraries(zhskin_piecewise_experiment PRIVATE zhskin_offline zhskin_runtime)
endif()
if(TARGET zhskin_offline)
  # Issue 9's SH-space refinement experiment (docs/generalisation.md).
  add_executable(zhskin_sh_objective_experiment sh_objective_experiment.cpp)
  target_link_libraries(zhskin_sh_objective_experiment PRIVATE zhskin_offline zhskin_runtime)
endif()
if(TARGET zhskin_offline)
  # The pose code's settings and synthetic-pose counts against held-out frames (docs/generalisation.md).
  add_executable(zhskin_pose_code_experiment pose_code_experiment.cpp)
  target_link_libraries(zhskin_pose_code_experiment PRIVATE zhskin_offline zhskin_runtime)
endif()
