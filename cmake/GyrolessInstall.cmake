# Install layout and the Debian packages (docs/systemd.md). Included last by the top-level
# CMakeLists.txt, once every target exists. Two components, one .deb each:
#
#   daemon -> package gyroless (what the flight computer needs: toml++, spdlog, fmt, libstdc++)
#     bin/gyrolessd
#     lib/systemd/system/gyrolessd@.service    (GYROLESS_SYSTEMD_UNITDIR)
#     lib/sysctl.d/60-gyroless.conf            net.core.rmem_max for the unprivileged service
#     /etc/gyroless/example.toml               conffiles (<prefix>/etc/... for a prefix other
#     /etc/default/gyroless                    than /usr, /usr/local; GYROLESS_CONFDIR)
#     share/doc/gyroless/                      README.md, docs/*.md, copyright, examples/
#   tools -> package gyroless-tools (the ground side: Ceres, LAPACK, ... for gyroless-cal)
#     bin/gyroless-cal, bin/gyroless-hil
#     share/doc/gyroless-tools/copyright
include(GNUInstallDirs)

set(GYROLESS_SYSTEMD_UNITDIR "lib/systemd/system" CACHE STRING
    "Where gyrolessd@.service is installed: relative to CMAKE_INSTALL_PREFIX, or absolute")
set(GYROLESS_CONFDIR "" CACHE STRING
    "Directory of NAME.toml for the unit: empty = /etc/gyroless for prefix /usr or /usr/local, else <prefix>/etc/gyroless")

# gyrolessd and gyroless-cal have their install rules next to their targets
# (daemon/CMakeLists.txt, calibration/CMakeLists.txt); gyroless-hil's is here.
install(TARGETS gyroless-hil RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR} COMPONENT tools)
set(_gyroless_have_cal 0)
if(TARGET gyroless-cal)
  set(_gyroless_have_cal 1)   # the install test expects it in bin/
endif()

# The unit, the example configuration and /etc/default/gyroless: paths are filled in at
# install time (the prefix of `cmake --install --prefix` and of CPack is only known then).
install(CODE "
  set(GYROLESS_UNIT_IN \"${PROJECT_SOURCE_DIR}/systemd/gyrolessd@.service.in\")
  set(GYROLESS_UNIT_OUT_DIR \"${PROJECT_BINARY_DIR}/systemd\")
  set(GYROLESS_BINDIR \"${CMAKE_INSTALL_BINDIR}\")
  set(GYROLESS_DOCDIR \"${CMAKE_INSTALL_DOCDIR}\")
  set(GYROLESS_SYSTEMD_UNITDIR \"${GYROLESS_SYSTEMD_UNITDIR}\")
  set(GYROLESS_CONFDIR \"${GYROLESS_CONFDIR}\")
  set(GYROLESS_EXAMPLE_TOML \"${PROJECT_SOURCE_DIR}/systemd/example.toml\")
  set(GYROLESS_DEFAULT_FILE \"${PROJECT_SOURCE_DIR}/systemd/default\")
  include(\"${CMAKE_CURRENT_LIST_DIR}/GyrolessInstallUnit.cmake\")
" COMPONENT daemon)
install(FILES systemd/60-gyroless.conf DESTINATION lib/sysctl.d COMPONENT daemon)

install(FILES README.md DESTINATION ${CMAKE_INSTALL_DOCDIR} COMPONENT daemon)
install(FILES LICENSE DESTINATION ${CMAKE_INSTALL_DOCDIR} RENAME copyright COMPONENT daemon)
install(FILES LICENSE DESTINATION ${CMAKE_INSTALL_DATAROOTDIR}/doc/gyroless-tools RENAME copyright
        COMPONENT tools)
file(GLOB _gyroless_docs CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/docs/*.md)
install(FILES ${_gyroless_docs} DESTINATION ${CMAKE_INSTALL_DOCDIR} COMPONENT daemon)
install(FILES systemd/example.toml systemd/realtime.conf config/examples/gyroless.toml
        DESTINATION ${CMAKE_INSTALL_DOCDIR}/examples COMPONENT daemon)

# ---- CPack: two .debs, gyroless and gyroless-tools -----------------------------------------
set(GYROLESS_DEB_MAINTAINER "The gyroless developers <gyroless@localhost>" CACHE STRING
    "Maintainer field of the .debs")
set(CPACK_GENERATOR DEB)
set(CPACK_PACKAGE_NAME gyroless)
set(CPACK_PACKAGE_VENDOR "The gyroless developers")
set(CPACK_PACKAGE_CONTACT "${GYROLESS_DEB_MAINTAINER}")
set(CPACK_PACKAGE_VERSION ${PROJECT_VERSION})
# Each package's synopsis is the first line of its component description below. CPackDeb
# prepends the package summary to it unless the summary is CPack's own default, so the
# summary is set to exactly that default.
set(CPACK_PACKAGE_DESCRIPTION_SUMMARY "${CMAKE_PROJECT_NAME} built using CMake")
set(CPACK_RESOURCE_FILE_LICENSE ${PROJECT_SOURCE_DIR}/LICENSE)
set(CPACK_PACKAGING_INSTALL_PREFIX /usr)
set(CPACK_DEB_COMPONENT_INSTALL ON)
set(CPACK_COMPONENTS_ALL daemon tools)
set(CPACK_DEBIAN_PACKAGE_MAINTAINER "${GYROLESS_DEB_MAINTAINER}")
set(CPACK_DEBIAN_PACKAGE_SECTION science)
set(CPACK_DEBIAN_PACKAGE_PRIORITY optional)
set(CPACK_DEBIAN_FILE_NAME DEB-DEFAULT)   # gyroless_0.1.0_amd64.deb, gyroless-tools_0.1.0_amd64.deb
set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS ON)    # Depends: per package, from dpkg-shlibdeps (dpkg-dev)
# Binaries without their debug information (RelWithDebInfo: 60 MB each otherwise).
set(CPACK_STRIP_FILES ON)

set(CPACK_DEBIAN_DAEMON_PACKAGE_NAME gyroless)
set(CPACK_DEBIAN_DAEMON_PACKAGE_RECOMMENDS "can-utils")
set(CPACK_DEBIAN_DAEMON_PACKAGE_SUGGESTS "gyroless-tools")
set(CPACK_COMPONENT_DAEMON_DESCRIPTION
"gyroless angular rate daemon (gyrolessd) and its systemd service
gyrolessd estimates body angular rate and angular acceleration from clusters
of seven triaxial accelerometers (Costello and Webb 2003) read from SocketCAN,
and publishes them as CANaerospace frames. It runs as the systemd service
gyrolessd@NAME (configuration /etc/gyroless/NAME.toml). This package is what a
flight computer needs; the calibration and test tools are in gyroless-tools.")

set(CPACK_DEBIAN_TOOLS_PACKAGE_NAME gyroless-tools)
set(CPACK_DEBIAN_TOOLS_PACKAGE_RECOMMENDS "gyroless (= ${PROJECT_VERSION}), can-utils, gnuplot-nox")
set(CPACK_COMPONENT_TOOLS_DESCRIPTION
"gyroless calibration and hardware-in-the-loop tools
gyroless-cal fits each accelerometer's sensitivity, cross-axis and bias terms
from spin-table recordings (Ceres). gyroless-hil simulates clusters, replays
them onto a CAN bus into gyrolessd and compares its output with the truth.")
if(NOT TARGET gyroless-cal)
  string(REPLACE "gyroless-cal fits" "(built without gyroless-cal) gyroless-cal would fit"
         CPACK_COMPONENT_TOOLS_DESCRIPTION "${CPACK_COMPONENT_TOOLS_DESCRIPTION}")
endif()

# Maintainer scripts (sysctl, daemon-reload, restart on upgrade, stop on removal, purge of the
# enablement) and the conffile list: the daemon package only.
set(_gyroless_deb_dir ${PROJECT_BINARY_DIR}/deb)
file(MAKE_DIRECTORY ${_gyroless_deb_dir})
file(WRITE ${_gyroless_deb_dir}/conffiles "/etc/gyroless/example.toml\n/etc/default/gyroless\n")
foreach(_script postinst prerm postrm)
  configure_file(${PROJECT_SOURCE_DIR}/systemd/deb/${_script} ${_gyroless_deb_dir}/${_script}
                 COPYONLY)
  file(CHMOD ${_gyroless_deb_dir}/${_script} PERMISSIONS OWNER_READ OWNER_WRITE OWNER_EXECUTE
       GROUP_READ GROUP_EXECUTE WORLD_READ WORLD_EXECUTE)
endforeach()
set(CPACK_DEBIAN_DAEMON_PACKAGE_CONTROL_EXTRA
    ${_gyroless_deb_dir}/conffiles ${_gyroless_deb_dir}/postinst ${_gyroless_deb_dir}/prerm
    ${_gyroless_deb_dir}/postrm)
set(CPACK_DEBIAN_PACKAGE_CONTROL_STRICT_PERMISSION ON)
include(CPack)

# ---- Tests of the installed tree -------------------------------------------------------------
# Not in a sanitizer build: a package of instrumented binaries is nothing anyone installs, and
# these tests check the layout and the Depends once per CI run (the default build).
if(GYROLESS_BUILD_TESTS AND NOT GYROLESS_SANITIZE)
  # Installs into a temporary DESTDIR (prefix /usr, like the .deb) and checks the file list and
  # the paths written into the unit. Needs the executables built (the default build).
  add_test(NAME systemd_install_tree
           COMMAND ${PROJECT_SOURCE_DIR}/systemd/tests/install_tree.sh
                   ${CMAKE_COMMAND} ${PROJECT_BINARY_DIR} ${_gyroless_have_cal})
  set_tests_properties(systemd_install_tree PROPERTIES LABELS "packaging" TIMEOUT 120)
  # systemd-analyze verify (and the offline security review) of an installed instance,
  # gyrolessd@test.service, in a temporary root; works without systemd as PID 1.
  add_test(NAME systemd_analyze_verify
           COMMAND ${PROJECT_SOURCE_DIR}/systemd/tests/analyze_verify.sh
                   ${CMAKE_COMMAND} ${PROJECT_BINARY_DIR})
  set_tests_properties(systemd_analyze_verify PROPERTIES LABELS "packaging" TIMEOUT 120
                       SKIP_RETURN_CODE 77)
  # cpack -G DEB into a temporary directory: control fields, conffiles, file list, the unit.
  add_test(NAME systemd_deb_package
           COMMAND ${PROJECT_SOURCE_DIR}/systemd/tests/deb_package.sh
                   ${PROJECT_BINARY_DIR} ${_gyroless_have_cal})
  set_tests_properties(systemd_deb_package PROPERTIES LABELS "packaging" TIMEOUT 300
                       SKIP_RETURN_CODE 77)
endif()
