# Every tests/<area>/*_test.cpp is its own GoogleTest executable, registered with ctest.
# Tests under tests/offline link the offline library; the rest only the runtime.
find_package(GTest REQUIRED)

function(zhskin_add_tests dir libs)
  file(GLOB srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${dir}/*_test.cpp)
  foreach(src ${srcs})
    get_filename_component(name ${src} NAME_WE)
    add_executable(${name} ${src} ${CMAKE_CURRENT_SOURCE_DIR}/support/test_support.cpp)
    target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/support)
    target_link_libraries(${name} PRIVATE ${libs} GTest::gtest GTest::gtest_main tinyexr::tinyexr PkgConfig::STB)
    target_compile_definitions(${name} PRIVATE
      ZHSKIN_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
      ZHSKIN_BINARY_DIR="${PROJECT_BINARY_DIR}"
      ZHSKIN_CLI="$<$<TARGET_EXISTS:zhskin>:$<TARGET_FILE:zhskin>>")
    add_test(NAME ${name} COMMAND ${name} WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
    set_tests_properties(${name} PROPERTIES TIMEOUT 900)
  endforeach()
endfunction()

zhskin_add_tests(runtime zhskin_runtime)
# The shading tests once more per ISA compiled in (ZHSKIN_ISA forces the kernels,
# zhskin/runtime/isa.hpp; a binary skips its tests where the CPU lacks the ISA).
foreach(isa IN LISTS ZHSKIN_SHADE_ISAS)
  foreach(t IN ITEMS shade_fast_test shade_fast_lit_test shade_alloc_test shade_isa_test)
    add_test(NAME ${t}_${isa} COMMAND ${t} WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
    set_tests_properties(${t}_${isa} PROPERTIES TIMEOUT 900 ENVIRONMENT ZHSKIN_ISA=${isa})
  endforeach()
endforeach()
foreach(isa IN LISTS ZHSKIN_KERNEL_ISAS)
  list(APPEND kernel_objects $<TARGET_OBJECTS:zhskin_kernels_${isa}>)
endforeach()
if(TARGET zhskin_crowd_tiles)
  list(APPEND kernel_objects $<TARGET_OBJECTS:zhskin_crowd_tiles>)
  target_compile_definitions(crowd_tiles_test PRIVATE ZHSKIN_TEST_HAVE_TILES=1)  # else it skips
endif()
add_test(NAME shade_kernels_symbols COMMAND ${CMAKE_COMMAND} -DNM=${CMAKE_NM} "-DOBJECTS=$<JOIN:${kernel_objects},|>"
  -P ${CMAKE_CURRENT_SOURCE_DIR}/runtime/kernel_symbols.cmake)
if(ZHSKIN_BUILD_GL)
  zhskin_add_tests(gl "zhskin_gl;zhskin_runtime;PkgConfig::EPOXY")
  # The shadow maps against the Embree shadow rays (light_shadows.hpp) when the offline library is built.
  if(ZHSKIN_BUILD_OFFLINE)
    target_link_libraries(shadow_map_test PRIVATE zhskin_offline)
    target_compile_definitions(shadow_map_test PRIVATE ZHSKIN_TEST_HAVE_RAYS=1)
  endif()
endif()
if(ZHSKIN_BUILD_OFFLINE)
  zhskin_add_tests(offline "zhskin_offline;zhskin_runtime;nlohmann_json::nlohmann_json;assimp::assimp")
  zhskin_add_tests(apps "zhskin_offline;zhskin_runtime;nlohmann_json::nlohmann_json")
  foreach(t IN ITEMS info_test bake_cli_test demo_test render_cli_test view_test bad_input_cli_test kill_resume_test
                     shade_cli_test augment_cli_test bake_mpi_test sub_clip_cli_test output_cli_test
                     survey_test static_character_cli_test)
    if(TARGET ${t})
      add_dependencies(${t} zhskin)
    endif()
  endforeach()
  # bake --mpi / --batch through the CLI; the MPI cases run under CMake's mpiexec.
  if(TARGET bake_mpi_test)
    add_dependencies(bake_mpi_test zhskin)
    if(ZHSKIN_WITH_MPI)
      target_compile_definitions(bake_mpi_test PRIVATE ZHSKIN_MPIEXEC="${MPIEXEC_EXECUTABLE}")
    endif()
  endif()
endif()

# The README's library example, compiled against the runtime library alone.
add_executable(example_shade_pose ${PROJECT_SOURCE_DIR}/examples/shade_pose.cpp)
target_link_libraries(example_shade_pose PRIVATE zhskin_runtime)
if(TARGET readme_example_test)
  add_dependencies(readme_example_test example_shade_pose)
  target_compile_definitions(readme_example_test PRIVATE
    ZHSKIN_EXAMPLE_SHADE_POSE="$<TARGET_FILE:example_shade_pose>")
endif()

# find_package(zhskin) from a tiny consumer project, against a real `cmake --install`.
add_test(NAME consumer_find_package
  COMMAND ${CMAKE_COMMAND}
    -DSOURCE_DIR=${PROJECT_SOURCE_DIR} -DBINARY_DIR=${PROJECT_BINARY_DIR}
    -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/consumer_work
    -P ${CMAKE_CURRENT_SOURCE_DIR}/consumer/run_consumer.cmake)
set_tests_properties(consumer_find_package PROPERTIES TIMEOUT 600)

# The Python module's tests (pytest), when the module is built (python/CMakeLists.txt).
if(TARGET zhskin_python)
  add_subdirectory(python)
endif()

# The source tree's structure (scripts/, issue 19), each checker with a self-test that it fails on
# made-up bad code: the library layering (check_layering.py: headers by library, no include from
# a higher library) and the sizes (check_structure.py: no source file in src/, include/ or apps/
# over 600 lines, no function over 120).
find_program(ZHSKIN_PYTHON3 NAMES python3 HINTS /usr/bin REQUIRED)
add_test(NAME layering COMMAND ${ZHSKIN_PYTHON3} ${PROJECT_SOURCE_DIR}/scripts/check_layering.py ${PROJECT_SOURCE_DIR})
add_test(NAME layering_self_test COMMAND ${ZHSKIN_PYTHON3} ${PROJECT_SOURCE_DIR}/scripts/check_layering.py --self-test)
add_test(NAME check_structure COMMAND ${ZHSKIN_PYTHON3} ${PROJECT_SOURCE_DIR}/scripts/check_structure.py
  --root ${PROJECT_SOURCE_DIR})
add_test(NAME check_structure_self_test COMMAND ${ZHSKIN_PYTHON3} ${PROJECT_SOURCE_DIR}/scripts/check_structure.py
  --self-test)
