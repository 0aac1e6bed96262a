cmake_minimum_required(VERSION 3.16)
project(mocap_estimator VERSION 0.1.0 LANGUAGES CXX)

# Data flows left to right through the folders:
#   src/io (C3D, CSV, UDP sources and sinks) -> src/core (Recording, Frame)
#   -> src/estimation (EKF, window smoother; factors in cost_functions/) -> sinks.
# src/model holds the rigid body and process models, src/sim the simulator,
# src/eval the metrics, src/app the pipelines that join sources, estimators and
# sinks (live run, tracking job, gap filling), src/tools the command-line mains.
#
# One library per layer. A layer may include and link only the layers below it:
#   mocap_core            Recording, Frame, Estimate          (Eigen)
#   mocap_io              -> core                             (sources and sinks)
#   mocap_model           -> core                             (rigid body, process models)
#   mocap_cost_functions  -> model                            (header-only Ceres factors)
#   mocap_estimation      -> core, model; cost_functions in its sources only
#   mocap_sim             -> core, model
#   mocap_eval            -> core, io, model, estimation, sim
#   mocap_serve           -> io                               (the browser view: HTTP server, page)
#   mocap_app             -> core, io, model, estimation, sim, serve
# Each layer's headers are reachable only through its own include root (a
# folder in the build tree that links to include/mocap/<layer>), which a target
# gets only by linking that layer: a wrong-way #include (for example of
# "mocap/estimation/..." in src/io) does not compile. `mocap` links every layer,
# for the tests, the tools and the benchmarks.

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
find_package(glog REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
# The browser view's HTTP server: Debian's libcpp-httplib-dev, a compiled
# library whose pkg-config file carries the macros (TLS, zlib, brotli support)
# that its ABI was built with; the header must be read with the same ones.
find_package(PkgConfig REQUIRED)
pkg_check_modules(CPP_HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib>=0.11)

set(MOCAP_WARNINGS -Wall -Wextra -Wno-unused-parameter)

# The include root of a layer: <build>/include_roots/<layer>/mocap/<layer> links
# to include/mocap/<layer> (cost_functions: <root>/cost_functions to the
# top-level folder), so that the headers keep their "mocap/<layer>/..." names.
function(mocap_include_root layer source_dir link_name out_var)
  set(root ${CMAKE_BINARY_DIR}/include_roots/${layer})
  get_filename_component(link_parent ${root}/${link_name} DIRECTORY)
  file(MAKE_DIRECTORY ${link_parent})
  file(CREATE_LINK ${source_dir} ${root}/${link_name} SYMBOLIC)
  set(${out_var} ${root} PARENT_SCOPE)
endfunction()

# The library of one layer: every src/<layer>/*.cc (a glob, so that new files
# join their layer), its own include root, PUBLIC for its own headers.
function(mocap_add_layer layer)
  file(GLOB sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/${layer}/*.cc)
  add_library(mocap_${layer} ${sources})
  mocap_include_root(${layer} ${CMAKE_CURRENT_SOURCE_DIR}/include/mocap/${layer} mocap/${layer} root)
  target_include_directories(mocap_${layer} PUBLIC ${root})
  target_compile_options(mocap_${layer} PRIVATE ${MOCAP_WARNINGS})
  set(MOCAP_${layer}_INCLUDE_ROOT ${root} PARENT_SCOPE)
endfunction()

mocap_add_layer(core)
target_link_libraries(mocap_core PUBLIC Eigen3::Eigen PRIVATE glog::glog)

mocap_add_layer(io)
target_link_libraries(mocap_io PUBLIC mocap_core PRIVATE glog::glog nlohmann_json::nlohmann_json)

mocap_add_layer(model)
# constant_velocity_3d.h uses ceres/rotation.h.
target_link_libraries(mocap_model PUBLIC mocap_core Ceres::ceres)

add_library(mocap_cost_functions INTERFACE)
mocap_include_root(cost_functions ${CMAKE_CURRENT_SOURCE_DIR}/cost_functions cost_functions
                   cost_functions_root)
target_include_directories(mocap_cost_functions INTERFACE ${cost_functions_root})
target_link_libraries(mocap_cost_functions INTERFACE mocap_model Ceres::ceres)

mocap_add_layer(estimation)
target_link_libraries(mocap_estimation PUBLIC mocap_core mocap_model Ceres::ceres
                      PRIVATE mocap_cost_functions)

mocap_add_layer(sim)
target_link_libraries(mocap_sim PUBLIC mocap_core mocap_model PRIVATE glog::glog)

mocap_add_layer(eval)
# paper_cases.h includes estimation and sim headers.
target_link_libraries(mocap_eval PUBLIC mocap_core mocap_estimation mocap_sim
                      PRIVATE mocap_io mocap_model glog::glog)

mocap_add_layer(serve)
# The page (HTML with its script inlined) as a C++ string, made at build time.
set(MOCAP_PAGE_DIR ${CMAKE_CURRENT_SOURCE_DIR}/src/serve/page)
set(MOCAP_PAGE_SOURCE ${CMAKE_BINARY_DIR}/generated/live_view_page.cc)
add_custom_command(
  OUTPUT ${MOCAP_PAGE_SOURCE}
  COMMAND ${CMAKE_COMMAND} -DHTML=${MOCAP_PAGE_DIR}/live_view.html -DJS=${MOCAP_PAGE_DIR}/live_view.js
          -DOUTPUT=${MOCAP_PAGE_SOURCE} -P ${CMAKE_CURRENT_SOURCE_DIR}/src/serve/embed_page.cmake
  DEPENDS ${MOCAP_PAGE_DIR}/live_view.html ${MOCAP_PAGE_DIR}/live_view.js
          ${CMAKE_CURRENT_SOURCE_DIR}/src/serve/embed_page.cmake
  COMMENT "Embedding the live view page")
target_sources(mocap_serve PRIVATE ${MOCAP_PAGE_SOURCE})
target_include_directories(mocap_serve PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src/serve)
target_link_libraries(mocap_serve PUBLIC nlohmann_json::nlohmann_json
                      PRIVATE mocap_io PkgConfig::CPP_HTTPLIB)

mocap_add_layer(app)
target_link_libraries(mocap_app PUBLIC mocap_core mocap_io mocap_model mocap_estimation mocap_sim
                      mocap_serve PRIVATE glog::glog nlohmann_json::nlohmann_json)

add_library(mocap INTERFACE)
target_link_libraries(mocap INTERFACE mocap_core mocap_io mocap_model mocap_cost_functions
                      mocap_estimation mocap_sim mocap_eval mocap_serve mocap_app
                      nlohmann_json::nlohmann_json)

# Command-line tools: every src/tools/<name>.cc is the main() of <name>.
file(GLOB MOCAP_TOOL_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/tools/*.cc)
foreach(tool_source ${MOCAP_TOOL_SOURCES})
  get_filename_component(tool_name ${tool_source} NAME_WE)
  add_executable(${tool_name} ${tool_source})
  target_link_libraries(${tool_name} PRIVATE mocap gflags)
  target_compile_options(${tool_name} PRIVATE ${MOCAP_WARNINGS})
endforeach()

# Experiments: every scripts/experiments/<name>.cc is experiment_<name> (a
# measurement for docs/RESULTS.md, built with the tools so that it cannot rot).
file(GLOB MOCAP_EXPERIMENT_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/scripts/experiments/*.cc)
foreach(experiment_source ${MOCAP_EXPERIMENT_SOURCES})
  get_filename_component(experiment_name ${experiment_source} NAME_WE)
  add_executable(experiment_${experiment_name} ${experiment_source})
  target_link_libraries(experiment_${experiment_name} PRIVATE mocap)
  target_compile_options(experiment_${experiment_name} PRIVATE ${MOCAP_WARNINGS})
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
