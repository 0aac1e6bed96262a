find_package(GTest REQUIRED)
include(GoogleTest)

# Registers one gtest file: tests/<name>.cc becomes the executable <name>.
function(mocap_add_test test_source)
  get_filename_component(test_name ${test_source} NAME_WE)
  add_executable(${test_name} ${test_source})
  target_link_libraries(${test_name} PRIVATE mocap GTest::gtest_main)
  target_compile_options(${test_name} PRIVATE ${MOCAP_WARNINGS})
  target_compile_definitions(${test_name} PRIVATE
    MOCAP_SHARED_DATA_DIR="${MOCAP_SHARED_DATA_DIR}"
    MOCAP_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    MOCAP_TOOLS_DIR="$<TARGET_FILE_DIR:mocap_estimator>")
  # A GTEST_SKIP (missing shared data, no chromium) shows as skipped, not passed.
  gtest_discover_tests(${test_name} DISCOVERY_TIMEOUT 60
                       WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}
                       PROPERTIES SKIP_REGULAR_EXPRESSION "\\[  SKIPPED \\]")
endfunction()

file(GLOB MOCAP_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cc)
foreach(test_source ${MOCAP_TEST_SOURCES})
  mocap_add_test(${test_source})
endforeach()

# The live view's tests talk HTTP with the client of the server's own library.
foreach(test_name live_view_server_test live_view_replay_test live_view_browser_test)
  if(TARGET ${test_name})
    target_link_libraries(${test_name} PRIVATE PkgConfig::CPP_HTTPLIB)
  endif()
endforeach()
