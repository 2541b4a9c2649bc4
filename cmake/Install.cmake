include(GNUInstallDirs)
include(CMakePackageConfigHelpers)

install(TARGETS sutura EXPORT suturaTargets
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
  RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR}
  INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
# Public headers only: detail/ folders stay private.
foreach(module collision tissue suture tools engine)
  install(DIRECTORY ${PROJECT_SOURCE_DIR}/${module}/include/sutura
    DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}
    FILES_MATCHING PATTERN "*.hpp" PATTERN "detail" EXCLUDE)
endforeach()
if(SUTURA_BUILD_APPS)
  install(TARGETS sutura_cli RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
endif()

install(EXPORT suturaTargets NAMESPACE sutura:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/sutura)
configure_package_config_file(${PROJECT_SOURCE_DIR}/cmake/suturaConfig.cmake.in
  ${PROJECT_BINARY_DIR}/suturaConfig.cmake
  INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/sutura)
write_basic_package_version_file(${PROJECT_BINARY_DIR}/suturaConfigVersion.cmake
  VERSION ${PROJECT_VERSION} COMPATIBILITY SameMinorVersion)
install(FILES ${PROJECT_BINARY_DIR}/suturaConfig.cmake ${PROJECT_BINARY_DIR}/suturaConfigVersion.cmake
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/sutura)
