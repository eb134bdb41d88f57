# `cmake --install` of the search core as a CMake package (docs/library.md):
#   find_package(posebench CONFIG REQUIRED)
#   target_link_libraries(app PRIVATE posebench::search)
#   #include <posebench/registry.h>
# Installed: lib/libposebench_search.a, the public headers and a generated version.h under
# include/posebench/ (search/CMakeLists.txt), and this package's config files. posebench::search links
# the archive whole (every method's registration with it) and OpenMP's runtime; it puts nothing but
# include/ on a consumer's compile line.
# Portability: the library is built for POSEBENCH_ARCH (the distance kernels and the stream's inner
# loops choose AVX-512 / AVX2 / scalar at run time either way); the `package` preset sets
# POSEBENCH_ARCH=x86-64 so the installed library runs on any x86-64 CPU.
if(NOT POSEBENCH_INSTALL)
  return()
endif()
include(CMakePackageConfigHelpers)
set(POSEBENCH_CMAKE_DIR ${CMAKE_INSTALL_LIBDIR}/cmake/posebench)
install(EXPORT posebenchTargets NAMESPACE posebench:: DESTINATION ${POSEBENCH_CMAKE_DIR} COMPONENT search)
configure_package_config_file(${CMAKE_CURRENT_LIST_DIR}/posebenchConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/posebenchConfig.cmake INSTALL_DESTINATION ${POSEBENCH_CMAKE_DIR})
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/posebenchConfigVersion.cmake
  COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/posebenchConfig.cmake ${CMAKE_CURRENT_BINARY_DIR}/posebenchConfigVersion.cmake
        DESTINATION ${POSEBENCH_CMAKE_DIR} COMPONENT search)
install(FILES ${PROJECT_SOURCE_DIR}/LICENSE DESTINATION ${CMAKE_INSTALL_DATADIR}/doc/posebench COMPONENT search)
