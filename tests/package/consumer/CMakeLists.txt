# A project outside posebench that uses the installed package, as a user's would (docs/library.md).
cmake_minimum_required(VERSION 3.25)
project(posebench_consumer LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 20)
find_package(posebench 0.1 CONFIG REQUIRED)
add_executable(consumer main.cpp)
target_link_libraries(consumer PRIVATE posebench::search)
