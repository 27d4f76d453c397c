cmake_minimum_required(VERSION 3.18...3.30)
project(vwspd_native LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_package(Python 3.13 COMPONENTS Interpreter Development.Module REQUIRED)
execute_process(
  COMMAND "${Python_EXECUTABLE}" -m nanobind --cmake_dir
  OUTPUT_STRIP_TRAILING_WHITESPACE OUTPUT_VARIABLE nanobind_ROOT)
find_package(nanobind CONFIG REQUIRED)
find_package(Threads REQUIRED)

nanobind_add_module(vwspd_native NB_STATIC NOSTRIP
  src/module.cpp src/octree.cpp src/wspd.cpp src/visibility.cpp src/cuts.cpp)
target_link_libraries(vwspd_native PRIVATE Threads::Threads)
if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  target_compile_options(vwspd_native PRIVATE -Wall -Wextra -O3 -g)
endif()

install(TARGETS vwspd_native LIBRARY DESTINATION .)
