# Runs at install time (install(CODE) from GyrolessInstall.cmake), when the final
# CMAKE_INSTALL_PREFIX is known: `cmake --install --prefix P` and CPack (prefix /usr, staged
# with DESTDIR) both change it after configuration, and the unit must name the installed paths.
#
# In: GYROLESS_UNIT_IN, GYROLESS_UNIT_OUT_DIR, GYROLESS_BINDIR, GYROLESS_DOCDIR,
#     GYROLESS_SYSTEMD_UNITDIR, GYROLESS_CONFDIR, GYROLESS_EXAMPLE_TOML, GYROLESS_DEFAULT_FILE
# Out: <unitdir>/gyrolessd@.service, <confdir>/example.toml, <confdir>/../default/gyroless

function(_gyroless_full out dir)
  if(IS_ABSOLUTE "${dir}")
    set(${out} "${dir}" PARENT_SCOPE)
  else()
    set(${out} "${CMAKE_INSTALL_PREFIX}/${dir}" PARENT_SCOPE)
  endif()
endfunction()

_gyroless_full(CMAKE_INSTALL_FULL_BINDIR "${GYROLESS_BINDIR}")
_gyroless_full(CMAKE_INSTALL_FULL_DOCDIR "${GYROLESS_DOCDIR}")
_gyroless_full(_unitdir "${GYROLESS_SYSTEMD_UNITDIR}")
if(GYROLESS_CONFDIR)
  _gyroless_full(GYROLESS_FULL_CONFDIR "${GYROLESS_CONFDIR}")
elseif(CMAKE_INSTALL_PREFIX STREQUAL "/usr" OR CMAKE_INSTALL_PREFIX STREQUAL "/usr/local")
  # A system install (the .deb, or make install on the machine): systemd and the admin look
  # in /etc, whatever the prefix of the binaries.
  set(GYROLESS_FULL_CONFDIR "/etc/gyroless")
else()
  # A staging tree or a self-contained prefix (/opt/gyroless, /tmp/stage): keep it inside.
  set(GYROLESS_FULL_CONFDIR "${CMAKE_INSTALL_PREFIX}/etc/gyroless")
endif()

# A private scratch copy per install run, so that concurrent installs from one build tree (to
# different prefixes, e.g. parallel tests) cannot mix them up; removed once installed.
string(RANDOM LENGTH 16 _tag)
set(_scratch "${GYROLESS_UNIT_OUT_DIR}/install-${_tag}")
configure_file("${GYROLESS_UNIT_IN}" "${_scratch}/gyrolessd@.service" @ONLY)
file(INSTALL DESTINATION "${_unitdir}" TYPE FILE FILES "${_scratch}/gyrolessd@.service")
file(REMOVE_RECURSE "${_scratch}")
file(INSTALL DESTINATION "${GYROLESS_FULL_CONFDIR}" TYPE FILE FILES "${GYROLESS_EXAMPLE_TOML}")
# /etc/default/gyroless beside /etc/gyroless (<prefix>/etc/default for a self-contained prefix).
get_filename_component(_etc "${GYROLESS_FULL_CONFDIR}" DIRECTORY)
file(INSTALL DESTINATION "${_etc}/default" TYPE FILE FILES "${GYROLESS_DEFAULT_FILE}"
     RENAME gyroless)
