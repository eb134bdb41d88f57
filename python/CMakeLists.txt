# The Python module posebench._core (python/src/module.cpp), built by scikit-build-core from
# python/pyproject.toml with POSEBENCH_PYTHON=ON and POSEBENCH_SEARCH_ONLY=ON. pybind11 is Debian's
# pybind11-dev (.ci/install-deps.sh).
find_package(Python 3.9 REQUIRED COMPONENTS Interpreter Development.Module)
find_package(pybind11 2.10 CONFIG REQUIRED)
pybind11_add_module(_core MODULE src/module.cpp)
# The object library: every method registers itself (search/CMakeLists.txt).
target_link_libraries(_core PRIVATE posebench::search posebench_data posebench_flags)
install(TARGETS _core LIBRARY DESTINATION posebench COMPONENT python)
