cmake_minimum_required(VERSION 3.16)
project(mocap_estimator VERSION 0.1.0 LANGUAGES CXX)

# Data flows left to right through the folders:
#   src/io (C3D, CSV, UDP sources and sinks) -> src/core (Recording, Frame)
#   -> src/estimation (EKF, window smoother; factors in cost_functions/) -> sinks.
# src/model holds the rigid body and process models, src/sim the simulator,
# src/eval the metrics, src/tools the command-line mains.

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(MOCAP_BUILD_TESTS "Build the GoogleTest suite" ON)
option(MOCAP_BUILD_BENCH "Build mocap_bench (Google Benchmark)" ON)
option(MOCAP_BUILD_FUZZERS "Build libFuzzer targets (needs clang)" OFF)
option(MOCAP_SANITIZE "Build everything with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
set(MOCAP_SHARED_DATA_DIR "${CMAKE_CURRENT_SOURCE_DIR}/../shared/data" CACHE PATH
    "Folder with the shared real captures (Vicon.c3d, ...); tests that need it skip when absent")

if(MOCAP_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(Ceres REQUIRED)
find_package(gflags REQUIRED)
find_package(glog QUIET)
find_package(nlohmann_json 3 REQUIRED)

set(MOCAP_WARNINGS -Wall -Wextra -Wno-unused-parameter)

# The library: one folder per stage of the data flow.
file(GLOB MOCAP_SOURCES CONFIGURE_DEPENDS
     ${CMAKE_CURRENT_SOURCE_DIR}/src/core/*.cc
     ${CMAKE_CURRENT_SOURCE_DIR}/src/io/*.cc
     ${CMAKE_CURRENT_SOURCE_DIR}/src/model/*.cc
     ${CMAKE_CURRENT_SOURCE_DIR}/src/estimation/*.cc
     ${CMAKE_CURRENT_SOURCE_DIR}/src/sim/*.cc
     ${CMAKE_CURRENT_SOURCE_DIR}/src/eval/*.cc
     ${CMAKE_CURRENT_SOURCE_DIR}/src/app/*.cc)
add_library(mocap ${MOCAP_SOURCES})
target_include_directories(mocap PUBLIC
  ${CMAKE_CURRENT_SOURCE_DIR}/include
  ${CMAKE_CURRENT_SOURCE_DIR})   # for "cost_functions/..."
target_link_libraries(mocap PUBLIC Ceres::ceres Eigen3::Eigen nlohmann_json::nlohmann_json)
target_compile_options(mocap PRIVATE ${MOCAP_WARNINGS})

# Command-line tools: every src/tools/<name>.cc is the main() of <name>.
file(GLOB MOCAP_TOOL_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/tools/*.cc)
foreach(tool_source ${MOCAP_TOOL_SOURCES})
  get_filename_component(tool_name ${tool_source} NAME_WE)
  add_executable(${tool_name} ${tool_source})
  target_link_libraries(${tool_name} PRIVATE mocap gflags)
  target_compile_options(${tool_name} PRIVATE ${MOCAP_WARNINGS})
endforeach()

if(MOCAP_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(MOCAP_BUILD_BENCH)
  add_subdirectory(bench)
endif()
if(MOCAP_BUILD_FUZZERS)
  add_subdirectory(tests/fuzz)
endif()
