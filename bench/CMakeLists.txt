find_package(benchmark REQUIRED)
file(GLOB MOCAP_BENCH_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
if(MOCAP_BENCH_SOURCES)
  add_executable(mocap_bench ${MOCAP_BENCH_SOURCES})
  target_link_libraries(mocap_bench PRIVATE mocap benchmark::benchmark)
  # BM_BatchSmoothCapture runs the tool itself in a child process (its peak RSS).
  target_compile_definitions(mocap_bench PRIVATE MOCAP_SHARED_DATA_DIR="${MOCAP_SHARED_DATA_DIR}"
                             MOCAP_ESTIMATOR_PATH="$<TARGET_FILE:mocap_estimator>")
  add_dependencies(mocap_bench mocap_estimator)
endif()
