find_package(Python 3.9 REQUIRED COMPONENTS Interpreter Development.Module)
find_package(pybind11 CONFIG REQUIRED)

# One module, composed of per-concept files (bind_*.cpp) registered in module.cpp.
file(GLOB SQAM_BIND_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
pybind11_add_module(_core MODULE ${SQAM_BIND_SOURCES})
target_link_libraries(_core PRIVATE sqam::sim sqam::sqam)
target_compile_definitions(_core PRIVATE SQAM_VERSION_INFO="${PROJECT_VERSION}")
install(TARGETS _core DESTINATION sqam_tools)
# The robot description ships with the package (sqam_tools.config.DEFAULT_CONFIG).

if(SQAM_GENERATE_STUBS)
  execute_process(COMMAND ${Python_EXECUTABLE} -c "import pybind11_stubgen"
                  RESULT_VARIABLE _stubgen_missing OUTPUT_QUIET ERROR_QUIET)
  if(_stubgen_missing)
    message(STATUS "pybind11-stubgen not found: no .pyi stubs generated")
  else()
    set(_stub_dir ${CMAKE_CURRENT_BINARY_DIR}/stubs)
    # sys.path is extended in-process: the environment's PYTHONPATH (pip's isolated build
    # environment lives there) must stay as it is.
    add_custom_command(TARGET _core POST_BUILD
      COMMAND ${Python_EXECUTABLE} -c
              "import sys; sys.path.insert(0, r'$<TARGET_FILE_DIR:_core>'); from pybind11_stubgen import main; sys.argv = ['pybind11-stubgen', '_core', '-o', r'${_stub_dir}', '--numpy-array-use-type-var']; main()"
      COMMENT "Generating _core.pyi with pybind11-stubgen" VERBATIM)
    install(FILES ${_stub_dir}/_core.pyi DESTINATION sqam_tools OPTIONAL)
  endif()
endif()
