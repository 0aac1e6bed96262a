# libFuzzer targets: tests/fuzz/<name>_fuzz.cc becomes <name>_fuzz. They link
# only the parsers they exercise (the C3D and CSV readers and writers, the
# Recording and the atomic file writer, the NatNet and QTM RT depacketizers), built with the
# fuzzer's sanitizers.
if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
  message(FATAL_ERROR "MOCAP_BUILD_FUZZERS needs clang (-DCMAKE_CXX_COMPILER=clang++)")
endif()
add_library(mocap_parsers STATIC
  ${PROJECT_SOURCE_DIR}/src/core/recording.cc
  ${PROJECT_SOURCE_DIR}/src/io/atomic_file.cc
  ${PROJECT_SOURCE_DIR}/src/io/c3d.cc
  ${PROJECT_SOURCE_DIR}/src/io/marker_csv.cc
  ${PROJECT_SOURCE_DIR}/src/io/natnet.cc
  ${PROJECT_SOURCE_DIR}/src/io/packet_codec.cc
  ${PROJECT_SOURCE_DIR}/src/io/qtm.cc
  ${PROJECT_SOURCE_DIR}/src/io/xml_text.cc)
# Only the core and io include roots (CMakeLists.txt at the top): the parsers
# cannot reach the estimation or any other layer.
target_include_directories(mocap_parsers PUBLIC ${MOCAP_core_INCLUDE_ROOT} ${MOCAP_io_INCLUDE_ROOT})
target_link_libraries(mocap_parsers PUBLIC Eigen3::Eigen glog::glog)
target_compile_options(mocap_parsers PRIVATE -fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=undefined)

file(GLOB MOCAP_FUZZ_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_fuzz.cc)
foreach(fuzz_source ${MOCAP_FUZZ_SOURCES})
  get_filename_component(fuzz_name ${fuzz_source} NAME_WE)
  add_executable(${fuzz_name} ${fuzz_source})
  target_link_libraries(${fuzz_name} PRIVATE mocap_parsers)
  target_compile_options(${fuzz_name} PRIVATE -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined)
  target_link_options(${fuzz_name} PRIVATE -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined)
endforeach()
