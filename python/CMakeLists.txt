# The Python module posebench._core (python/src/module.cpp), built by scikit-build-core from the root
# pyproject.toml with POSEBENCH_PYTHON=ON and POSEBENCH_SEARCH_ONLY=ON. pybind11 is Debian's
# pybind11-dev (.ci/install-deps.sh). docs/python.md.
find_package(Python 3.9 REQUIRED COMPONENTS Interpreter Development.Module)
find_package(pybind11 2.10 CONFIG REQUIRED)
# The peers (FLANN, nanoflann, ANN, FAISS, hnswlib) register through the same registry as our methods:
# their adapters, linked whole like the core, make every method `posebench search --list` shows
# available from Python. A SEARCH_ONLY build has no bench/ folder of targets, so the module builds the
# adapters itself, exactly as bench/CMakeLists.txt does.
if(NOT TARGET posebench_peers)
  file(GLOB POSEBENCH_PEER_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/bench/peers/*.cpp)
  add_library(posebench_peers STATIC ${POSEBENCH_PEER_SOURCES})
  target_include_directories(posebench_peers PUBLIC ${PROJECT_SOURCE_DIR})
  target_link_libraries(posebench_peers PUBLIC "$<LINK_LIBRARY:WHOLE_ARCHIVE,posebench_search>"
                        flann::flann_cpp nanoflann::nanoflann faiss ANN::ANN hnswlib::hnswlib)
endif()
pybind11_add_module(_core MODULE src/module.cpp)
target_link_libraries(_core PRIVATE "$<LINK_LIBRARY:WHOLE_ARCHIVE,posebench_peers>" posebench_data posebench_flags)
# posebench.__version__ is the project's version (project() in the root CMakeLists.txt, the same as
# pyproject.toml's, which tests/test_posebench.py checks).
target_compile_definitions(_core PRIVATE POSEBENCH_VERSION="${PROJECT_VERSION}")
# The shared libraries the module needs at run time are the system's (docs/python.md): found through
# the default search path, as Debian installs them.
install(TARGETS _core LIBRARY DESTINATION posebench COMPONENT python)
