# Installs sutura to a fresh prefix, then configures, builds and runs a tiny
# outside project against it with find_package(sutura CONFIG REQUIRED).
add_test(NAME consumer.install_and_link
  COMMAND ${CMAKE_COMMAND}
    -DSUTURA_BINARY_DIR=${PROJECT_BINARY_DIR}
    -DCONSUMER_SOURCE_DIR=${CMAKE_CURRENT_SOURCE_DIR}/project
    -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/work
    -DSCENE=${PROJECT_SOURCE_DIR}/assets/scenes/vessel.json
    -P ${CMAKE_CURRENT_SOURCE_DIR}/run_consumer.cmake)
set_tests_properties(consumer.install_and_link PROPERTIES LABELS consumer TIMEOUT 300)
