# The search core: one interface (index.h), one file per method, one registry.
# It depends on nothing but Eigen and OpenMP: peer libraries live in bench/peers.
#
# Methods register from static initialisers (POSEBENCH_REGISTER_INDEX at the bottom of each method
# file). A static archive drops object files nothing references, and their registrations with them,
# so the core is compiled once as an OBJECT library: whoever links it gets every object file, hence
# every method, with no whole-archive flag and no hand-written list of methods. A new search/*.cpp
# joins through the glob below.
#   posebench_search_objects  the object files; exported and installed as posebench::search
#                             (cmake/posebenchConfig.cmake.in). Warnings and -march are PRIVATE.
#   posebench_search          a static archive of the same objects for the in-tree libraries, which
#                             link it whole and take posebench_flags from it (as before).
file(GLOB POSEBENCH_SEARCH_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(posebench_search_objects OBJECT ${POSEBENCH_SEARCH_SOURCES})
target_include_directories(posebench_search_objects PUBLIC
  $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/posebench>)
target_link_libraries(posebench_search_objects
  PUBLIC Eigen3::Eigen OpenMP::OpenMP_CXX
  PRIVATE $<BUILD_INTERFACE:posebench_flags>)
set_target_properties(posebench_search_objects PROPERTIES EXPORT_NAME search)
add_library(posebench::search ALIAS posebench_search_objects)

add_library(posebench_search STATIC $<TARGET_OBJECTS:posebench_search_objects>)
target_include_directories(posebench_search PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(posebench_search PUBLIC posebench_flags Eigen3::Eigen OpenMP::OpenMP_CXX)

if(POSEBENCH_INSTALL)
  # Headers keep their "search/..." include spelling under include/posebench/.
  file(GLOB POSEBENCH_SEARCH_HEADERS ${CMAKE_CURRENT_SOURCE_DIR}/*.h)
  install(FILES ${POSEBENCH_SEARCH_HEADERS} DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/posebench/search
          COMPONENT search)
  install(TARGETS posebench_search_objects EXPORT posebenchTargets
          OBJECTS DESTINATION ${CMAKE_INSTALL_LIBDIR}/posebench/objects COMPONENT search)
endif()
