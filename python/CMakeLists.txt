# The zhskin Python module (issue 23; docs/python.md): a thin pybind11 layer over the offline and
# runtime libraries, built when Python 3 with NumPy and pybind11 are found.
#   build tree: build/python/zhskin/ (__init__.py and the extension _zhskin*.so): PYTHONPATH=build/python
#   install:    <prefix>/${ZHSKIN_PYTHON_INSTALL_DIR}/zhskin, finding the libraries by RPATH
#
# The interpreter: Python3_EXECUTABLE, by default Debian's /usr/bin/python3 where it exists (the
# one python3-numpy and pybind11-dev belong to; a pyenv python3 first on the PATH has no NumPy).
if(ZHSKIN_SANITIZE OR ZHSKIN_BUILD_FUZZ)
  # An interpreter that was not started with the sanitizer runtime cannot load an instrumented module.
  message(STATUS "zhskin Python module: not built under sanitizers (ZHSKIN_SANITIZE / ZHSKIN_BUILD_FUZZ)")
  return()
endif()
if(NOT DEFINED Python3_EXECUTABLE AND EXISTS /usr/bin/python3)
  set(Python3_EXECUTABLE /usr/bin/python3 CACHE FILEPATH "Python interpreter of the zhskin module")
endif()
find_package(Python3 3.8 COMPONENTS Interpreter Development.Module NumPy)
if(NOT Python3_FOUND)
  message(STATUS "zhskin Python module: not built (no Python 3 with its headers and NumPy; Debian: python3-dev python3-numpy)")
  return()
endif()
find_package(pybind11 2.6 CONFIG QUIET)
if(NOT pybind11_FOUND)
  message(STATUS "zhskin Python module: not built (pybind11 not found; Debian: pybind11-dev)")
  return()
endif()
message(STATUS "zhskin Python module: ${Python3_EXECUTABLE} (${Python3_VERSION}), pybind11 ${pybind11_VERSION}")

set(ZHSKIN_PYTHON_EXECUTABLE ${Python3_EXECUTABLE} CACHE INTERNAL "the interpreter the module is built for")
set(ZHSKIN_PYTHON_INSTALL_DIR "lib/python${Python3_VERSION_MAJOR}.${Python3_VERSION_MINOR}/site-packages"
    CACHE STRING "Where `cmake --install` puts the zhskin package, relative to the prefix")
set(ZHSKIN_PYTHON_PACKAGE_DIR ${PROJECT_BINARY_DIR}/python/zhskin)

# NO_EXTRAS: no link-time optimisation (the libraries it calls do the work), no stripping.
file(GLOB ZHSKIN_PYTHON_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
pybind11_add_module(zhskin_python MODULE NO_EXTRAS ${ZHSKIN_PYTHON_SOURCES})
target_link_libraries(zhskin_python PRIVATE zhskin_offline zhskin_runtime TBB::tbb)
target_include_directories(zhskin_python PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_compile_definitions(zhskin_python PRIVATE ZHSKIN_VERSION="${PROJECT_VERSION}")
# The extension lives inside the package folder; its libraries are found from the build tree
# by CMake's build RPATH, and after install relative to the extension.
file(RELATIVE_PATH ZHSKIN_PYTHON_TO_LIBDIR /${ZHSKIN_PYTHON_INSTALL_DIR}/zhskin /${CMAKE_INSTALL_LIBDIR})
set_target_properties(zhskin_python PROPERTIES
  OUTPUT_NAME _zhskin
  LIBRARY_OUTPUT_DIRECTORY ${ZHSKIN_PYTHON_PACKAGE_DIR}
  INSTALL_RPATH "$ORIGIN/${ZHSKIN_PYTHON_TO_LIBDIR}")

# The pure-Python part, copied next to the extension (configure_file re-copies it on change).
file(GLOB ZHSKIN_PYTHON_FILES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/zhskin/*.py)
foreach(f ${ZHSKIN_PYTHON_FILES})
  get_filename_component(name ${f} NAME)
  configure_file(${f} ${ZHSKIN_PYTHON_PACKAGE_DIR}/${name} COPYONLY)
endforeach()

install(TARGETS zhskin_python LIBRARY DESTINATION ${ZHSKIN_PYTHON_INSTALL_DIR}/zhskin)
install(FILES ${ZHSKIN_PYTHON_FILES} DESTINATION ${ZHSKIN_PYTHON_INSTALL_DIR}/zhskin)
