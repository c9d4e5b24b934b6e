cmake_minimum_required(VERSION 3.20)
project(zhskin VERSION 0.1.0 LANGUAGES CXX)

# zhskin: shadowed relighting of skinned characters with 1D BRDFs (Nowrouzezahrai et al. 2008).
#   zhskin_runtime : SH/ZH math, BRDF operators, lighting, runtime character, skinning, shading.
#                    No assimp, no Embree.
#   zhskin_offline : import (assimp), bake (Embree), fit.  Depends on zhskin_runtime.
#   zhskin         : the command-line tool (apps/zhskin).

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "" FORCE)
endif()

# Portable x86-64 baseline for what users build: x86-64-v3 (AVX2 + FMA), never -march=native.
set(ZHSKIN_ARCH_FLAGS "-march=x86-64-v3" CACHE STRING "Target ISA flags")
option(BUILD_SHARED_LIBS "Build zhskin's libraries as shared libraries" ON)
option(ZHSKIN_BUILD_TESTS "Build the test suite" ON)
option(ZHSKIN_BUILD_BENCH "Build the benchmarks" ON)
option(ZHSKIN_BUILD_OFFLINE "Build the offline library (assimp, Embree)" ON)
option(ZHSKIN_BUILD_GL "Build the OpenGL library (EGL, libepoxy): GPU shading and rendering" ON)

# ccache, when installed, shares compiled objects between build directories and clones
# (paths are made relative to the source tree).
find_program(ZHSKIN_CCACHE ccache)
if(ZHSKIN_CCACHE AND NOT CMAKE_CXX_COMPILER_LAUNCHER)
  set(CMAKE_CXX_COMPILER_LAUNCHER ${CMAKE_COMMAND} -E env CCACHE_BASEDIR=${PROJECT_SOURCE_DIR} ${ZHSKIN_CCACHE})
endif()

add_compile_options(${ZHSKIN_ARCH_FLAGS} -fopenmp-simd -Wall -Wextra -Wno-unused-parameter)

# Sanitizers for every target (make test-asan: address,undefined; docs/robustness.md); any
# report aborts. ZHSKIN_BUILD_FUZZ adds the libFuzzer targets of fuzz/ (clang only).
set(ZHSKIN_SANITIZE "" CACHE STRING "Sanitizers for every target, e.g. address,undefined")
option(ZHSKIN_BUILD_FUZZ "Build the libFuzzer targets in fuzz/ (needs clang)" OFF)
if(ZHSKIN_SANITIZE)
  add_compile_options(-fsanitize=${ZHSKIN_SANITIZE} -fno-sanitize-recover=all -fno-omit-frame-pointer)
  add_link_options(-fsanitize=${ZHSKIN_SANITIZE})
endif()
if(ZHSKIN_BUILD_FUZZ)
  add_compile_options(-fsanitize=fuzzer-no-link)
endif()

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(TBB REQUIRED)
find_package(tinyexr REQUIRED)   # writing EXR (tests)
find_package(OpenEXR REQUIRED)   # reading EXR: Blender's maps are DWAB-compressed
find_package(PkgConfig REQUIRED)
pkg_check_modules(STB REQUIRED IMPORTED_TARGET stb)

include(GNUInstallDirs)

# ---- runtime library -------------------------------------------------------
file(GLOB ZHSKIN_RUNTIME_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/src/runtime/*.cpp)
add_library(zhskin_runtime ${ZHSKIN_RUNTIME_SOURCES})
add_library(zhskin::runtime ALIAS zhskin_runtime)
target_include_directories(zhskin_runtime PUBLIC
  $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
# Eigen's fixed-size alignment must not depend on the consumer's ISA flags (AVX changes it
# from 16 to 32 bytes), or structs holding Eigen members would differ across the ABI.
target_compile_definitions(zhskin_runtime PUBLIC EIGEN_MAX_STATIC_ALIGN_BYTES=16)
target_link_libraries(zhskin_runtime PUBLIC Eigen3::Eigen TBB::tbb
  PRIVATE OpenEXR::OpenEXR PkgConfig::STB)
set_target_properties(zhskin_runtime PROPERTIES EXPORT_NAME runtime)
# The fast CPU kernels (src/runtime/kernels/shade_kernels.cpp: skinning and METHOD.md §5 steps 1-5),
# compiled once per ISA into the runtime library and chosen at run time (zhskin/runtime/isa.hpp; the
# environment variable ZHSKIN_ISA forces one): scalar (no vector code), avx2 (x86-64-v3) and, where
# the compiler takes x86-64-v4, avx512 (16 lanes per register). The rest of the library keeps
# ZHSKIN_ARCH_FLAGS. The lane loops call sqrt: without errno it vectorises (nothing reads errno).
# Without FP traps (nothing enables them) GCC if-converts a lane loop's selects around divisions
# and float/int conversions on AVX2 too, which has no masked operations (the lit modes' lanes,
# src/runtime/kernels/shade_lit_lanes.inl); the values are IEEE's either way.
include(CheckCXXCompilerFlag)
check_cxx_compiler_flag("-march=x86-64-v4 -mprefer-vector-width=512" ZHSKIN_CXX_HAS_X86_64_V4)
set(ZHSKIN_KERNEL_ISAS scalar avx2)
if(ZHSKIN_CXX_HAS_X86_64_V4)
  list(APPEND ZHSKIN_KERNEL_ISAS avx512)
  target_compile_definitions(zhskin_runtime PRIVATE ZHSKIN_HAVE_AVX512_KERNELS=1)
endif()
set(ZHSKIN_KERNEL_ISA_scalar 0)
set(ZHSKIN_KERNEL_ISA_avx2 1)
set(ZHSKIN_KERNEL_ISA_avx512 2)
set(ZHSKIN_KERNEL_FLAGS_scalar -fno-tree-vectorize -fno-tree-slp-vectorize)
set(ZHSKIN_KERNEL_FLAGS_avx2 -march=x86-64-v3)
set(ZHSKIN_KERNEL_FLAGS_avx512 -march=x86-64-v4 -mprefer-vector-width=512 -Wno-maybe-uninitialized)
foreach(isa IN LISTS ZHSKIN_KERNEL_ISAS)
  add_library(zhskin_kernels_${isa} OBJECT ${PROJECT_SOURCE_DIR}/src/runtime/kernels/shade_kernels.cpp)
  target_include_directories(zhskin_kernels_${isa} PRIVATE ${PROJECT_SOURCE_DIR}/include)
  target_compile_definitions(zhskin_kernels_${isa} PRIVATE ZHSKIN_KERNEL_ISA=${ZHSKIN_KERNEL_ISA_${isa}}
    EIGEN_MAX_STATIC_ALIGN_BYTES=16)
  target_compile_options(zhskin_kernels_${isa} PRIVATE -fno-math-errno -fno-trapping-math ${ZHSKIN_KERNEL_FLAGS_${isa}})
  target_link_libraries(zhskin_kernels_${isa} PRIVATE Eigen3::Eigen TBB::tbb)
  target_sources(zhskin_runtime PRIVATE $<TARGET_OBJECTS:zhskin_kernels_${isa}>)
endforeach()
# The pose code's batched MLP layer in AVX-512 registers (pose_code_kernels.hpp).
if(ZHSKIN_CXX_HAS_X86_64_V4)
  add_library(zhskin_pose_code_avx512 OBJECT ${PROJECT_SOURCE_DIR}/src/runtime/kernels/pose_code_kernels.cpp)
  target_compile_options(zhskin_pose_code_avx512 PRIVATE -march=x86-64-v4 -mprefer-vector-width=512)
  target_sources(zhskin_runtime PRIVATE $<TARGET_OBJECTS:zhskin_pose_code_avx512>)
endif()
# A crowd's int8 step 1 on AMX-BF16 tiles (Isa::amx, src/runtime/crowd_tiles.hpp), where the
# compiler has the AMX intrinsics; it runs only where the CPU has them and Linux grants the tile
# state (isa.cpp), else the avx512 kernels' FMA loop does the same work.
check_cxx_compiler_flag("-march=x86-64-v4 -mamx-tile -mamx-bf16 -mavx512bf16" ZHSKIN_CXX_HAS_AMX)
if(ZHSKIN_CXX_HAS_X86_64_V4 AND ZHSKIN_CXX_HAS_AMX)
  add_library(zhskin_crowd_tiles OBJECT ${PROJECT_SOURCE_DIR}/src/runtime/kernels/crowd_tiles.cpp)
  target_compile_options(zhskin_crowd_tiles PRIVATE -march=x86-64-v4 -mamx-tile -mamx-bf16 -mavx512bf16
    -Wno-maybe-uninitialized -Wno-uninitialized)  # (GCC 12: its intrinsics' _mm512_undefined)
  target_sources(zhskin_runtime PRIVATE $<TARGET_OBJECTS:zhskin_crowd_tiles>)
  target_compile_definitions(zhskin_runtime PRIVATE ZHSKIN_HAVE_AMX_KERNELS=1)
  target_compile_definitions(zhskin_kernels_avx512 PRIVATE ZHSKIN_HAVE_AMX_KERNELS=1)
  set(ZHSKIN_SHADE_ISAS ${ZHSKIN_KERNEL_ISAS} amx)  # what ZHSKIN_ISA may name (tests/CMakeLists.txt)
else()
  set(ZHSKIN_SHADE_ISAS ${ZHSKIN_KERNEL_ISAS})
endif()

set(ZHSKIN_EXPORT_TARGETS zhskin_runtime)

# ---- OpenGL library: headless EGL context, GPU shading, rendering ------------
if(ZHSKIN_BUILD_GL)
  pkg_check_modules(EPOXY REQUIRED IMPORTED_TARGET epoxy)
  file(GLOB ZHSKIN_GL_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/src/gl/*.cpp)
  add_library(zhskin_gl ${ZHSKIN_GL_SOURCES})
  add_library(zhskin::gl ALIAS zhskin_gl)
  target_include_directories(zhskin_gl PUBLIC
    $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/include>
    $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
  target_link_libraries(zhskin_gl PUBLIC zhskin_runtime PRIVATE PkgConfig::EPOXY)
  set_target_properties(zhskin_gl PROPERTIES EXPORT_NAME gl)
  list(APPEND ZHSKIN_EXPORT_TARGETS zhskin_gl)
endif()

# ---- offline library -------------------------------------------------------
if(ZHSKIN_BUILD_OFFLINE)
  find_package(assimp REQUIRED)
  find_package(embree 3 REQUIRED)
  file(GLOB ZHSKIN_OFFLINE_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/src/offline/*.cpp)
  add_library(zhskin_offline ${ZHSKIN_OFFLINE_SOURCES})
  add_library(zhskin::offline ALIAS zhskin_offline)
  target_include_directories(zhskin_offline PUBLIC
    $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/include>
    $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
  target_link_libraries(zhskin_offline PUBLIC zhskin_runtime PRIVATE assimp::assimp embree TBB::tbb)
  set_target_properties(zhskin_offline PROPERTIES EXPORT_NAME offline)
  list(APPEND ZHSKIN_EXPORT_TARGETS zhskin_offline)

  # ---- command-line tool ---------------------------------------------------
  find_package(CLI11 REQUIRED)
  find_package(nlohmann_json REQUIRED)
  file(GLOB ZHSKIN_APP_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/apps/zhskin/*.cpp)
  add_executable(zhskin ${ZHSKIN_APP_SOURCES})
  target_link_libraries(zhskin PRIVATE zhskin_offline zhskin_runtime CLI11::CLI11
    nlohmann_json::nlohmann_json PkgConfig::STB TBB::tbb)
  if(ZHSKIN_BUILD_GL)
    target_link_libraries(zhskin PRIVATE zhskin_gl PkgConfig::EPOXY)
    target_compile_definitions(zhskin PRIVATE ZHSKIN_HAVE_GL=1)
    # `zhskin view` (apps/zhskin/view_app.cpp): GLFW and Dear ImGui (Debian's static libimgui.a,
    # built position-independent, with its glfw and opengl3 backends).
    pkg_check_modules(IMGUI IMPORTED_TARGET imgui)
    pkg_check_modules(GLFW IMPORTED_TARGET glfw3)
    if(IMGUI_FOUND AND GLFW_FOUND)
      target_link_libraries(zhskin PRIVATE PkgConfig::IMGUI PkgConfig::GLFW ${CMAKE_DL_LIBS})
      target_compile_definitions(zhskin PRIVATE ZHSKIN_HAVE_VIEWER=1)
    endif()
  endif()
  install(TARGETS zhskin RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})

  # ---- distributed bakes over MPI (optional): zhskin bake --mpi -------------
  # A static library linked into the tool only; without MPI, `bake --mpi` says so.
  find_package(MPI COMPONENTS CXX)
  option(ZHSKIN_WITH_MPI "Build zhskin bake --mpi (distributed bakes over MPI)" ${MPI_CXX_FOUND})
  if(ZHSKIN_WITH_MPI)
    if(NOT MPI_CXX_FOUND)
      message(FATAL_ERROR "ZHSKIN_WITH_MPI is ON but CMake found no MPI (Debian: libopenmpi-dev openmpi-bin)")
    endif()
    file(GLOB ZHSKIN_MPI_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/src/mpi/*.cpp)
    add_library(zhskin_mpi STATIC ${ZHSKIN_MPI_SOURCES})
    target_include_directories(zhskin_mpi PRIVATE ${PROJECT_SOURCE_DIR}/src/offline)
    target_link_libraries(zhskin_mpi PUBLIC zhskin_offline MPI::MPI_CXX PRIVATE TBB::tbb)
    target_link_libraries(zhskin PRIVATE zhskin_mpi)
    target_compile_definitions(zhskin PRIVATE ZHSKIN_HAVE_MPI=1)
  endif()
endif()

# ---- install / package -----------------------------------------------------
install(TARGETS ${ZHSKIN_EXPORT_TARGETS} EXPORT zhskinTargets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
# Headers by library (include/zhskin/<library>/): a runtime-only build ships only the runtime's.
install(DIRECTORY include/zhskin/runtime DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/zhskin)
if(ZHSKIN_BUILD_OFFLINE)
  install(DIRECTORY include/zhskin/offline DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/zhskin)
endif()
if(ZHSKIN_BUILD_GL)
  install(DIRECTORY include/zhskin/gl DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/zhskin)
endif()
install(EXPORT zhskinTargets NAMESPACE zhskin:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/zhskin)
include(CMakePackageConfigHelpers)
configure_package_config_file(cmake/zhskinConfig.cmake.in
  ${PROJECT_BINARY_DIR}/zhskinConfig.cmake INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/zhskin)
write_basic_package_version_file(${PROJECT_BINARY_DIR}/zhskinConfigVersion.cmake
  COMPATIBILITY SameMinorVersion)
install(FILES ${PROJECT_BINARY_DIR}/zhskinConfig.cmake ${PROJECT_BINARY_DIR}/zhskinConfigVersion.cmake
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/zhskin)

# ---- Python module (python/, docs/python.md): when pybind11 and NumPy are found ----
option(ZHSKIN_BUILD_PYTHON "Build the zhskin Python module when pybind11 and NumPy are found" ON)
if(ZHSKIN_BUILD_PYTHON AND ZHSKIN_BUILD_OFFLINE)
  add_subdirectory(python)
endif()

# ---- tests and benchmarks --------------------------------------------------
if(ZHSKIN_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(ZHSKIN_BUILD_BENCH)
  add_subdirectory(bench)
endif()
if(ZHSKIN_BUILD_FUZZ)
  add_subdirectory(fuzz)
endif()
