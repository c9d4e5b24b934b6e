# The Python module's pytest suites (docs/python.md): one ctest per tests/python/test_*.py, run
# by the interpreter the module was built for, against the build tree's package.
file(GLOB ZHSKIN_PYTHON_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.py)
foreach(test ${ZHSKIN_PYTHON_TESTS})
  get_filename_component(name ${test} NAME_WE)
  add_test(NAME python_${name}
    COMMAND ${ZHSKIN_PYTHON_EXECUTABLE} -m pytest -q -p no:cacheprovider ${test}
    WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR})
  set_tests_properties(python_${name} PROPERTIES TIMEOUT 900
    ENVIRONMENT "PYTHONPATH=${PROJECT_BINARY_DIR}/python;ZHSKIN_CLI=$<TARGET_FILE:zhskin>;ZHSKIN_SOURCE_DIR=${PROJECT_SOURCE_DIR};MPLBACKEND=Agg;PYTHONDONTWRITEBYTECODE=1")
endforeach()
