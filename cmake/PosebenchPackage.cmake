# `cmake --install` of the search core as a CMake package (docs/library.md):
#   find_package(posebench CONFIG REQUIRED)
#   target_link_libraries(app PRIVATE posebench::search)
# posebench::search is an object library (search/CMakeLists.txt): linking it brings every method's
# registration with it. It needs Eigen3 and OpenMP, found again by the config file.
# Portability: the installed objects are built for POSEBENCH_ARCH (the distance kernels choose
# AVX-512 / AVX2 / scalar at run time either way); the `package` preset sets POSEBENCH_ARCH=x86-64
# so the installed library runs on any x86-64 CPU.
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
